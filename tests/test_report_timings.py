"""Stage reports that git tracks hold no timings: two runs of the same data write the
same bytes, and the timings go to reports/timings/ (gitignored) instead."""

from __future__ import annotations

import json
from pathlib import Path

from contactguard.io import split_timings, write_report_atomically


def _report(wall: float) -> dict:
    return {
        "frames": 10,
        "wall_s": wall,
        "frames_per_s": 10 / wall,
        "offline": {"samples": 5, "render_s": wall / 2},
        "sessions": [{"session_id": "a", "solve_s": wall / 4, "bytes": 3}, {"session_id": "b", "bytes": 4}],
        "reference": {"window_s": 2.0},  # a setting, not a timing
    }


def test_a_rerun_with_other_timings_writes_the_same_report(tmp_path: Path) -> None:
    target, timings = tmp_path / "reports" / "label.json", tmp_path / "reports" / "timings"
    write_report_atomically(_report(1.0), target, timings)
    first = target.read_bytes()
    write_report_atomically(_report(2.5), target, timings)
    assert target.read_bytes() == first
    report = json.loads(first)
    assert report == {
        "frames": 10,
        "offline": {"samples": 5},
        "sessions": [{"session_id": "a", "bytes": 3}, {"session_id": "b", "bytes": 4}],
        "reference": {"window_s": 2.0},
    }
    # the last run's timings, in the same nesting
    assert json.loads((timings / "label.json").read_text()) == {
        "wall_s": 2.5, "frames_per_s": 4.0, "offline": {"render_s": 1.25}, "sessions": [{"solve_s": 0.625}, None],
    }


def test_a_report_without_timings_is_unchanged() -> None:
    report = {"n": 1, "items": [1, 2], "nested": {"a": None}}
    assert split_timings(report) == (report, None)
