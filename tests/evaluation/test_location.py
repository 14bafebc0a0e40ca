"""The location and force figures on the unseen sessions (evaluation.location)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from contactguard.evaluation.config import EvaluateConfig, LocationConfig
from contactguard.evaluation.location import error_by_arc_length, error_by_force, evaluate_targets, multiset_percentile


def _table() -> pd.DataFrame:
    rows = []
    for k, (kind, s_true) in enumerate([("abs", 20.0), ("abs", 30.0), ("hand", 12.0), ("hand", 33.0)]):
        n = 300
        contact = np.zeros(n, np.int8)
        contact[50:120] = 1
        contact[180:260] = 1
        rows.append(pd.DataFrame({
            "session_id": f"s{k}", "material": kind, "t_ns": np.arange(n) * 10_000_000,
            "gt_contact": contact, "label": np.roll(contact, 3),
            "gt_s_mm": np.where(contact == 1, s_true, np.nan),
            "label_s_mm": np.where(np.roll(contact, 3) == 1, s_true + 0.3, np.nan),
            "gt_force_n": np.where(contact == 1, np.linspace(0.0, 2.0, n), 0.0),
        }))
    return pd.concat(rows, ignore_index=True)


def test_location_errors_per_kind_against_truth_and_vision_with_intervals() -> None:
    table = _table()
    rng = np.random.default_rng(0)
    # the estimate is off by 0.5 mm on abs and by 3 mm on hands
    off = np.where(table["material"] == "abs", 0.5, 3.0)
    location = table["gt_s_mm"].fillna(0.0).to_numpy() + off * rng.choice([-1.0, 1.0], len(table))
    force = table["gt_force_n"].to_numpy() * 1.1  # 10 % high everywhere
    out = evaluate_targets(table, {"location": location, "force": force}, EvaluateConfig())
    gt = out["ground_truth"]
    assert abs(gt["by_kind"]["abs"]["median_abs_mm"] - 0.5) < 1e-9 and abs(gt["by_kind"]["hand"]["median_abs_mm"] - 3.0) < 1e-9
    assert abs(gt["by_kind"]["abs"]["median_abs_pct"] - 100 * 0.5 / 35.0) < 1e-9
    # 4 contact events per kind: the interval resamples events, not samples
    assert gt["by_kind"]["abs"]["events"] == 4 and gt["overall"]["events"] == 8
    lo, hi = gt["overall"]["median_abs_mm_ci95"]
    assert 0.5 <= lo <= gt["overall"]["median_abs_mm"] <= hi <= 3.0
    # against the vision label (0.3 mm from the truth, 3 samples late)
    assert out["vision"]["by_kind"]["abs"]["n"] == int(((table["label"] == 1) & (table["material"] == "abs")).sum())
    # force: only true contacts above 0.2 N count, and 10 % high reads 10 %
    f = out["force"]
    assert f["overall"]["n"] == int(((table["gt_contact"] == 1) & (table["gt_force_n"] > 0.2)).sum())
    assert abs(f["overall"]["relative"]["median_abs_pct"] - 10.0) < 1e-6


def test_error_by_arc_length_bins_the_true_location() -> None:
    table = _table()
    location = table["gt_s_mm"].fillna(0.0).to_numpy() + np.where(table["gt_s_mm"] > 25, 2.0, 0.1)
    bins = error_by_arc_length(table, location, 2.5, 35.0)
    by_lo = {b["s_lo_mm"]: b for b in bins}
    assert set(by_lo) == {10.0, 20.0, 30.0, 32.5}
    assert abs(by_lo[30.0]["median_abs_mm"] - 2.0) < 1e-9 and abs(by_lo[20.0]["median_abs_mm"] - 0.1) < 1e-9


def test_the_location_error_is_also_read_by_true_force_and_above_the_force_floor() -> None:
    """A graze is placed worse than a press: by true force, and the location
    on the contacts the force's figures count (above 0.2 N) beside every contact's."""
    table = _table()
    table["gt_force_n"] *= 0.25  # each session's first contact 0.08-0.2 N, its second 0.3-0.43 N
    force = table["gt_force_n"].to_numpy()
    # 4 mm off below 0.2 N, 0.5 mm above
    location = table["gt_s_mm"].fillna(0.0).to_numpy() + np.where(force < 0.2, 4.0, 0.5)
    bins = error_by_force(table, location, [0.0, 0.2, 0.35])
    assert [(b["force_lo_n"], b["force_hi_n"]) for b in bins] == [(0.0, 0.2), (0.2, 0.35), (0.35, None)]
    assert [b["median_abs_mm"] for b in bins] == [4.0, 0.5, 0.5]
    contact = (table["gt_contact"] == 1).to_numpy()
    assert sum(b["n"] for b in bins) == contact.sum() and abs(sum(b["share"] for b in bins) - 1.0) < 1e-12
    out = evaluate_targets(table, {"location": location}, EvaluateConfig())
    pressed = out["ground_truth_above_force_min"]
    assert pressed["force_min_n"] == 0.2 and pressed["overall"]["n"] == int((contact & (force > 0.2)).sum())
    assert abs(pressed["overall"]["median_abs_mm"] - 0.5) < 1e-9
    assert error_by_force(table.drop(columns="gt_force_n"), location, [0.0]) == []
    with pytest.raises(ValueError, match="force_bins_n must increase"):
        LocationConfig(force_bins_n=[0.5, 0.1])


def test_the_event_bootstrap_reads_each_draw_as_numpy_reads_the_concatenated_draw() -> None:
    # given contact events of different lengths, with tied values, drawn with replacement
    rng = np.random.default_rng(0)
    for trial in range(500):
        sizes = rng.integers(1, 40, rng.integers(2, 20))
        events = [np.round(np.abs(rng.normal(size=n)) * 10, trial % 3) for n in sizes]
        pick = rng.integers(0, len(sizes), len(sizes))
        values = np.concatenate(events)
        event = np.repeat(np.arange(len(sizes)), sizes)
        order = np.argsort(values, kind="stable")
        cumulative = np.cumsum(np.bincount(pick, minlength=len(sizes))[event[order]])
        draw = np.concatenate([events[i] for i in pick])
        # then the percentile read off the samples sorted once equals numpy's of the draw, to the bit
        for q in (0.0, 2.5, 50.0, 90.0, 97.5, 100.0):
            assert multiset_percentile(values[order], cumulative, q) == np.percentile(draw, q)
