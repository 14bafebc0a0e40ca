"""Frame segmentation and collision labels (the ``label`` stage's library)."""

