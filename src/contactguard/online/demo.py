"""``contactguard demo``: an unseen session through the champion, as sound and as a plot."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from contactguard import paths
from contactguard.errors import DatasetError
from contactguard.io import atomic_path
from contactguard import artifact
from contactguard.online.model import RECORDING_LAYOUT_FIX, check_features, check_layout
from contactguard.recordings.sessions_table import read_sessions
from contactguard.online.runner import build_detector, replay_trace
from contactguard.online.sound import Trace, render_trace, write_wav
from contactguard.online.sources import read_recording


def pick_unseen(session_id: str | None, sessions_path: Path = paths.SESSIONS) -> dict[str, Any]:
    """The manifest row of ``session_id``, or of the first unseen session."""
    sessions = read_sessions(sessions_path, "run the pipeline first (dvc repro) so there are sessions to replay", DatasetError)
    if session_id is not None:
        rows = sessions[sessions["session_id"] == session_id]
        if rows.empty:
            raise DatasetError(f"{sessions_path}: no session {session_id!r}; pick one of {', '.join(sessions['session_id'].astype(str))}")
    else:
        rows = sessions[sessions["role"] == "unseen"].sort_values("session_id")
        if rows.empty:
            raise DatasetError(f"{sessions_path}: no unseen session; record or simulate one (role unseen) and re-run ingest")
    return dict(rows.iloc[0])


def plot_trace(trace: Trace, labels: tuple[np.ndarray, np.ndarray] | None, thresholds: Any, title: str, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t0 = trace.start_ns
    fig, ax = plt.subplots(figsize=(10, 3.6), constrained_layout=True)
    if labels is not None and len(labels[0]):
        ax.fill_between((labels[0] - t0) / 1e9, 0, labels[1], step="post", color="tab:orange", alpha=0.25, label="vision label (collision)")
    ax.plot((trace.t_ns - t0) / 1e9, trace.p, lw=0.9, color="tab:blue", label="collision probability")
    ax.step((trace.t_ns - t0) / 1e9, trace.state * 1.04, where="post", lw=1.2, color="tab:red", label="state (hysteresis)")
    ax.axhline(thresholds.on, color="grey", ls="--", lw=0.7)
    ax.axhline(thresholds.off, color="grey", ls=":", lw=0.7)
    ax.set_ylim(-0.03, 1.1)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("probability")
    ax.set_title(title)
    ax.legend(loc="upper right", fontsize=8)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def run_demo(cfg: Any, tracking_uri: str | None, session_id: str | None, source: Any = None) -> tuple[Path, Path, str]:
    """``source``: the ``source`` section the session is read with (as ingest read it)."""
    import pandas as pd

    row = pick_unseen(session_id)
    sid = str(row["session_id"])
    model = check_features(artifact.load(cfg.model_uri, tracking_uri))
    # lost peaks held as ingest held them (source.fill_nan_max_samples)
    detector, _ = build_detector(model, cfg, *([source.fill_nan_max_samples] if source is not None else []))
    session = read_recording(str(row["source_path"]), source)
    check_layout(model, session.meta.channel_names, f"recording {row['source_path']} (session {sid})", RECORDING_LAYOUT_FIX)
    trace = replay_trace(detector, session)
    labels = None
    if paths.UNSEEN.exists():
        table = pd.read_parquet(paths.UNSEEN, columns=["session_id", "t_ns", "label"])
        mine = table[table["session_id"] == sid].sort_values("t_ns")
        labels = (mine["t_ns"].to_numpy(np.int64), mine["label"].to_numpy(np.float64))
    out = Path(cfg.demo_dir)
    wav = write_wav(render_trace(trace, cfg.sound, cfg.sensor_timeout_s), cfg.sound.sample_rate_hz, out / f"{sid}.wav")
    title = f"{sid} ({row.get('material', '?')}): {model.describe()}"
    png = plot_trace(trace, labels, detector.thresholds, title, out / f"{sid}.png")
    summary = f"{len(trace.p)} samples, {int(np.abs(np.diff(trace.state.astype(int))).sum()) if len(trace.state) else 0} state changes"
    if labels is not None and len(labels[0]):
        idx = np.searchsorted(trace.t_ns, labels[0])
        ok = idx < len(trace.t_ns)
        agree = float((trace.state[idx[ok]] == labels[1][ok]).mean()) if ok.any() else float("nan")
        summary += f", state agrees with the vision labels on {agree:.1%} of labelled samples"
    return wav, png, summary
