"""Where the evaluate stage writes (keep in step with dvc.yaml's evaluate stage).

Built from :mod:`contactguard.paths` so the project keeps one root for every path.
"""

from __future__ import annotations

from contactguard import paths

METRICS = paths.METRICS  # nested numbers only: dvc metrics diff / dvc exp show
PROMOTION = paths.REPORTS / "promotion.json"  # the registry decision, in words
MODEL_CARD = paths.MODEL_CARD
FIGURES = paths.FIGURES / "evaluate"  # PNG: timeline_<library>, roc, confusion, per_kind
ROC = paths.PLOTS / "evaluate" / "roc"  # <library>.json: fpr, tpr, threshold rows for DVC
DATASET_JSON = paths.PROCESSED / "dataset.json"
