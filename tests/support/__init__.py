"""Generators of synthetic data for the tests and benchmarks (not shipped in the
package): recordings (``support.recordings``), camera scenes with known contact
(``support.vision``) and offline feature tables (``support.tuning``)."""
