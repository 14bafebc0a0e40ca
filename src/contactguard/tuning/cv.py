"""The two cross-validations every configuration gets.

``kfold``: the paper's shuffled k-fold. Neighbouring samples of one recording
(10 ms apart) land in train and test, so it measures interpolation within the
recorded placements. ``grouped``: leave one placement out (or GroupKFold over
``placement_id``), which measures what matters in use, a new place.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contactguard.errors import DatasetError
from contactguard.tuning.config import CVConfig

KINDS = ("kfold", "grouped")


@dataclass(frozen=True)
class Folds:
    """One cross-validation: its splits, and for grouped folds the held-out groups."""

    kind: str
    splits: tuple[tuple[np.ndarray, np.ndarray], ...]
    held_out: tuple[str, ...]  # per fold: the held-out placement(s), or "fold i"

    def __len__(self) -> int:
        return len(self.splits)


def kfold(n_rows: int, cfg: CVConfig, seed: int) -> Folds:
    from sklearn.model_selection import KFold

    if n_rows < cfg.k:
        raise DatasetError(f"k-fold with k={cfg.k} needs at least {cfg.k} rows, got {n_rows}")
    splitter = KFold(n_splits=cfg.k, shuffle=cfg.shuffle, random_state=seed if cfg.shuffle else None)
    splits = tuple((tr, te) for tr, te in splitter.split(np.zeros((n_rows, 1))))
    return Folds("kfold", splits, tuple(f"fold {i}" for i in range(len(splits))))


def grouped(groups: np.ndarray, cfg: CVConfig) -> Folds:
    """Leave one placement out (``group_folds`` 0) or GroupKFold(``group_folds``)."""
    from sklearn.model_selection import GroupKFold, LeaveOneGroupOut

    g = np.asarray(groups)
    unique = np.unique(g)
    if len(unique) < 2:
        raise DatasetError(
            f"grouped cross-validation needs at least 2 placements, the offline data has {len(unique)}; "
            "record more placements or set cv.select_by=kfold"
        )
    if cfg.group_folds and cfg.group_folds > len(unique):
        raise DatasetError(f"cv.group_folds={cfg.group_folds} but the offline data has only {len(unique)} placements")
    splitter = LeaveOneGroupOut() if cfg.group_folds == 0 else GroupKFold(n_splits=cfg.group_folds)
    splits = tuple((tr, te) for tr, te in splitter.split(np.zeros((len(g), 1)), groups=g))
    held = tuple(",".join(str(v) for v in np.unique(g[te])) for _, te in splits)
    return Folds("grouped", splits, held)


def make_folds(groups: np.ndarray, cfg: CVConfig, seed: int) -> dict[str, Folds]:
    return {"kfold": kfold(len(groups), cfg, seed), "grouped": grouped(groups, cfg)}
