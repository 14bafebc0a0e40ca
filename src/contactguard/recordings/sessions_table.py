"""Reading ``data/interim/sessions.parquet``, the session manifest ingest
writes (one row per session: ``session_id``, ``role``, ``material``,
``placement_id``, ``channel_names``, ``source_path``, ``meta_json``...).

``meta_json`` is the recording's own metadata as JSON text; the simulator
records its camera clock there (``extra.camera_clock``), which only the
measurements of label and align quality read, never the pipeline itself.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd

from contactguard.errors import ContactguardError, RecordingError


def read_sessions(
    path: str | Path, hint: str = "run 'contactguard stage ingest' first", missing: type[ContactguardError] = RecordingError
) -> pd.DataFrame:
    """The session table at ``path``, or one line naming the file and what to do
    (``missing``: the error for an absent table)."""
    p = Path(path)
    if not p.exists():
        raise missing(f"{p}: not found; {hint}")
    try:
        return pd.read_parquet(p)
    except Exception as err:  # pyarrow raises several types for a broken file
        raise RecordingError(f"{p}: not a readable Parquet table ({err.__class__.__name__}); re-run ingest") from None


def camera_clock(meta_json: Any) -> dict[str, float] | None:
    """The simulator's camera clock from one session's ``meta_json``:
    ``{"offset_ns", "drift_ppm"}``, or None where none was recorded (real recordings)."""
    try:
        extra = json.loads(meta_json).get("extra", {}) if isinstance(meta_json, str) else {}
    except (json.JSONDecodeError, AttributeError):
        return None
    clock = extra.get("camera_clock") if isinstance(extra, dict) else None
    if isinstance(clock, dict) and "offset_ns" in clock:
        return {"offset_ns": float(clock["offset_ns"]), "drift_ppm": float(clock.get("drift_ppm", 0.0))}
    return None


def camera_clocks(sessions: pd.DataFrame) -> dict[str, dict[str, float]]:
    """``{session_id: camera clock}`` for the sessions that recorded one."""
    if "meta_json" not in sessions.columns:
        return {}
    clocks = {str(sid): camera_clock(m) for sid, m in zip(sessions["session_id"], sessions["meta_json"])}
    return {sid: c for sid, c in clocks.items() if c is not None}
