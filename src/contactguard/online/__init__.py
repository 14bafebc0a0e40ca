"""The online runner: sensor sources, the fast predictor, OSC out, sound
(docs/online.md)."""

# The config module imports every section model; loading it first lets
# ``contactguard.online.config`` be imported on its own without a cycle.
import contactguard.config  # noqa: F401
