"""Evaluation on the unseen sessions: sample- and event-level metrics, figures,
the gates and the model card (the ``evaluate`` stage's library)."""
