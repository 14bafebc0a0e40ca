"""Which location or force configuration train keeps (training.regression.choose):
trees must beat the simpler choice by more than the folds' noise to be kept."""

from __future__ import annotations

from typing import Any

import numpy as np

from contactguard.learners.config import RegressionConfig
from contactguard.training.regression import choose, fold_of


def _row(label: str, complexity: int, folds: list[float]) -> dict[str, Any]:
    return {"label": label, "complexity": complexity, "folds": folds, "out_of_fold": {"mean_abs": float(np.mean(folds))}}


def test_a_simpler_choice_within_the_folds_noise_is_kept() -> None:
    """The trees are better on average but worse in two folds of three: the
    baseline alone is kept; with select_rule min, the trees."""
    search = [_row("the baseline alone", 0, [2.50, 1.29, 1.41]), _row("150 trees, depth 3", 450, [1.55, 1.34, 2.01]), _row("depth 5", 750, [1.77, 1.42, 2.53])]
    assert choose(search, RegressionConfig(select_rule="one_se"))["label"] == "the baseline alone"
    assert choose(search, RegressionConfig(select_rule="min"))["label"] == "150 trees, depth 3"


def test_trees_that_beat_it_in_every_fold_are_kept() -> None:
    search = [_row("the baseline alone", 0, [2.5, 2.0, 2.2]), _row("150 trees, depth 3", 450, [1.5, 1.1, 1.3]), _row("depth 5", 750, [1.4, 1.0, 1.35])]
    # depth 5 is the smallest, depth 3 within its noise, the baseline alone far off
    assert choose(search, RegressionConfig(select_rule="one_se"))["label"] == "150 trees, depth 3"


def test_every_row_is_predicted_in_one_fold_of_whole_placements() -> None:
    groups = np.repeat(np.array(["p0", "p1", "p2", "p3", "probe0", "probe1"]), 5)
    fold = fold_of(groups, RegressionConfig(group_folds=3))
    assert sorted(set(fold.tolist())) == [0, 1, 2]
    for g in np.unique(groups):
        assert len(set(fold[groups == g].tolist())) == 1
