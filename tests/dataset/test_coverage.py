"""Coverage of bend by free motion and contact: the bend comes from the motor
state, each sample counts its period, and a bin that holds contact without
any free motion is named."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from contactguard.dataset.coverage import (
    bend_coverage,
    contact_only_bins,
    coverage_document,
    coverage_markdown,
    group_kind,
    lever_arms_m,
)
from contactguard.errors import DatasetError

LEVER_M = 2.5e-3
PERIOD_NS = 10_000_000  # 100 Hz


def _session(sid: str, role: str, placement: str, material: str, bends_deg: list[float], labels: list[int], t0_ns: int):
    """Aligned samples and motor rows of one session, one sample per (bend, label)."""
    t = t0_ns + np.arange(len(bends_deg), dtype=np.int64) * PERIOD_NS
    b = np.deg2rad(bends_deg)
    table = pd.DataFrame({"session_id": sid, "role": role, "placement_id": placement, "material": material, "t_ns": t, "label": labels})
    motors = pd.DataFrame({"session_id": sid, "t_ns": t, "position_left_m": 2.5e-4 + LEVER_M * b,
                           "position_right_m": 2.5e-4 - LEVER_M * b, "tension_left_n": 5.0, "tension_right_n": 5.0})
    return table, motors


@pytest.fixture()
def small():  # type: ignore[no-untyped-def]
    parts = [
        # a placement: contact only at -62 deg, free near straight
        _session("s-p0", "offline", "p0", "abs", [1.0] * 300 + [-62.0] * 200, [0] * 300 + [1] * 200, 0),
        # free sweeps: free at -62 deg too
        _session("s-free0", "offline", "free0", "abs", [-62.0] * 50 + [40.0] * 50, [0] * 100, 10**12),
        # an unseen hand touch at 22 deg
        _session("s-hand", "unseen", "u-hand-0", "hand", [22.0] * 100, [1] * 30 + [0] * 70, 2 * 10**12),
    ]
    return pd.concat([p[0] for p in parts], ignore_index=True), pd.concat([p[1] for p in parts], ignore_index=True)


def test_seconds_per_bin_come_from_the_motor_bend_and_the_label(small) -> None:  # type: ignore[no-untyped-def]
    table, motors = small
    cov = bend_coverage(table, motors, LEVER_M)
    row = cov.set_index(["role", "group", "bin_lo_deg"])
    assert row.loc[("offline", "placements", -65.0), "contact_s"] == pytest.approx(2.0)
    assert row.loc[("offline", "placements", -65.0), "free_s"] == 0
    assert row.loc[("offline", "placements", 0.0), "free_s"] == pytest.approx(3.0)
    assert row.loc[("offline", "free", -65.0), "free_s"] == pytest.approx(0.5)
    assert row.loc[("unseen", "hand", 20.0), ["free_s", "contact_s"]].tolist() == pytest.approx([0.7, 0.3])
    # every second of every sample is counted once
    assert cov[["free_s", "contact_s"]].to_numpy().sum() == pytest.approx(len(table) * PERIOD_NS * 1e-9)
    assert cov.attrs["samples_without_motor_state"] == 0


def test_a_bin_with_contact_and_no_free_motion_is_named_with_and_without_the_free_sweeps(small) -> None:  # type: ignore[no-untyped-def]
    table, motors = small
    cov = bend_coverage(table, motors, LEVER_M)
    assert contact_only_bins(cov, "offline") == []
    assert contact_only_bins(cov, "offline", ("placements", "probe")) == [-65.0]
    doc = coverage_document(cov)
    assert doc["contact_only_bins_deg"] == {"offline": [], "offline_without_free": [-65.0], "unseen": []}
    json.dumps(doc)  # written as reports/coverage.json
    md = coverage_markdown(cov)
    assert "| -65 to -60 | 0.0 / 2.0 |" not in md and "| -65 to -60 |  / 2.0 | 0.5 /  |" in md
    assert "without the free sweeps: [-65.0]" in md


def test_the_lever_arm_comes_from_the_session_meta_when_recorded(small) -> None:  # type: ignore[no-untyped-def]
    table, motors = small
    sessions = pd.DataFrame({
        "session_id": ["s-p0", "s-free0", "s-hand"],
        "meta_json": [json.dumps({"extra": {"cables": {"lever_arm_mm": 5.0}}}), json.dumps({"extra": {}}), None],
    })
    arms = lever_arms_m(sessions, LEVER_M)
    assert arms == {"s-p0": 5e-3, "s-free0": LEVER_M, "s-hand": LEVER_M}
    cov = bend_coverage(table, motors, arms)
    # twice the lever arm halves the bend: -62 deg of strokes reads as -31 deg
    assert set(cov.loc[cov["group"] == "placements", "bin_lo_deg"]) == {0.0, -35.0}


def test_samples_far_from_any_motor_reading_are_left_out_and_counted(small) -> None:  # type: ignore[no-untyped-def]
    table, motors = small
    cov = bend_coverage(table, motors[motors["session_id"] != "s-hand"], LEVER_M)
    assert cov.attrs["samples_without_motor_state"] == 100
    assert "hand" not in set(cov["group"])


def test_a_motor_table_without_positions_is_refused_by_name(small) -> None:  # type: ignore[no-untyped-def]
    table, motors = small
    with pytest.raises(DatasetError, match="motors.parquet: lacks column\\(s\\) position_right_m"):
        bend_coverage(table, motors.drop(columns=["position_right_m"]), LEVER_M)


def test_group_kinds() -> None:
    assert [group_kind("offline", p, "abs") for p in ("p3", "probe0", "free0")] == ["placements", "probe", "free"]
    assert group_kind("unseen", "u-foam-2", "foam") == "foam"
