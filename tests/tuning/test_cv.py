"""The two cross-validations: k-fold is seeded and shuffled; grouped folds hold
out whole placements, so no placement is ever in train and test at once."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from contactguard.errors import DatasetError
from contactguard.tuning.config import CVConfig
from contactguard.tuning.cv import grouped, kfold, make_folds

GROUPS = np.repeat(np.array(["0", "1", "2", "3", "4"]), 40)


def test_leave_one_placement_out_holds_out_each_placement_once() -> None:
    folds = grouped(GROUPS, CVConfig(k=4))
    assert len(folds) == 5
    assert sorted(folds.held_out) == ["0", "1", "2", "3", "4"]
    for tr, te in folds.splits:
        assert set(GROUPS[tr]).isdisjoint(GROUPS[te])
        assert len(tr) + len(te) == len(GROUPS)


def test_group_kfold_when_asked() -> None:
    folds = grouped(GROUPS, CVConfig(k=4, group_folds=2))
    assert len(folds) == 2
    for tr, te in folds.splits:
        assert set(GROUPS[tr]).isdisjoint(GROUPS[te])


def test_kfold_is_shuffled_and_seeded() -> None:
    cfg = CVConfig(k=4)
    a, b, c = kfold(200, cfg, seed=1), kfold(200, cfg, seed=1), kfold(200, cfg, seed=2)
    assert len(a) == 4
    for (tra, tea), (trb, teb) in zip(a.splits, b.splits, strict=True):
        np.testing.assert_array_equal(tea, teb)
    assert not np.array_equal(a.splits[0][1], c.splits[0][1])
    # shuffled: a test fold is not one contiguous block of the recording
    assert np.diff(a.splits[0][1]).max() > 1


def test_one_placement_cannot_be_cross_validated_by_group() -> None:
    with pytest.raises(DatasetError, match="at least 2 placements.*cv.select_by=kfold"):
        make_folds(np.zeros(50, dtype=int), CVConfig(k=4), seed=0)
    with pytest.raises(DatasetError, match="group_folds=6 but the offline data has only 5"):
        grouped(GROUPS, CVConfig(k=4, group_folds=6))
    with pytest.raises(ValidationError, match="group_folds"):
        CVConfig(k=4, group_folds=1)
