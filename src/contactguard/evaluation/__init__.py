"""Evaluation on the unseen sessions: sample- and event-level metrics, figures,
the gates and the model card (the ``evaluate`` stage's library)."""

# The config module imports every section model; loading it first lets
# ``contactguard.evaluation.config`` be imported on its own without a cycle.
import contactguard.config  # noqa: F401
