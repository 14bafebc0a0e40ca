"""Time alignment of FBG samples with camera labels, per-sample features, the
dataset tables (the ``align`` stage's library)."""

