"""The hysteresis thresholds chosen from a validation ROC: stable where Youden's
J cannot tell thresholds apart, and still driven by the data where it can."""

from __future__ import annotations

import numpy as np
import pytest

from contactguard.decision import choose_thresholds


def _flat_top(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Well separated classes: every threshold from about 0.2 to 0.85 gives
    nearly the same J, and its argmax falls wherever the noise puts it."""
    rng = np.random.default_rng(seed)
    y = (rng.random(20_000) < 0.25).astype(int)
    p = np.where(y == 1, rng.uniform(0.85, 1.0, y.size), rng.uniform(0.0, 0.2, y.size))
    flip = rng.random(y.size) < 0.03  # a few samples anywhere
    p = np.where(flip, rng.uniform(0.0, 1.0, y.size), p)
    return y, p


def test_a_flat_top_gives_the_preferred_threshold_whatever_the_noise() -> None:
    argmax_on, chosen_on = set(), set()
    for seed in range(6):
        y, p = _flat_top(seed)
        argmax_on.add(choose_thresholds(y, p, j_tolerance=0.0).on)
        t = choose_thresholds(y, p)
        chosen_on.add(t.on)
        assert t.off == pytest.approx(t.on - 0.2)
    assert len(argmax_on) > 1  # the plain argmax moves with the noise
    assert chosen_on == {0.6}


def test_the_data_still_moves_the_threshold_when_the_preferred_one_is_poor() -> None:
    rng = np.random.default_rng(1)
    y = (rng.random(20_000) < 0.3).astype(int)
    # collisions score 0.25 to 0.5: at 0.6 they would all be missed
    p = np.where(y == 1, rng.uniform(0.25, 0.5, y.size), rng.uniform(0.0, 0.2, y.size))
    t = choose_thresholds(y, p)
    assert 0.3 <= t.on <= 0.5
    assert np.mean(p[y == 1] >= t.on) > 0.7


def test_the_threshold_stays_within_its_bounds_and_one_class_gives_the_defaults() -> None:
    rng = np.random.default_rng(2)
    y = (rng.random(5000) < 0.3).astype(int)
    p = np.where(y == 1, rng.uniform(0.05, 0.2, y.size), rng.uniform(0.0, 0.05, y.size))
    assert choose_thresholds(y, p).on == 0.3  # the ROC says 0.05; never that trigger-happy
    assert choose_thresholds(np.zeros(100), rng.random(100)).on == 0.6
