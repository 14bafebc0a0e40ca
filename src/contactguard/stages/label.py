"""``contactguard stage label``: vision collision labels for every camera frame.

Reads data/interim/{frames,sessions,ground_truth}.parquet; writes
data/labels/labels.parquet, reports/label.json and reports/figures/labels.png.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pandas as pd

from contactguard import paths
from contactguard.config import load_params
from contactguard.errors import RecordingError
from contactguard.io import write_report_atomically, write_table_atomically
from contactguard.recordings.sessions_table import read_sessions

FIGURE = paths.FIGURES / "labels.png"


def read_optional_table(path: Path, columns: list[str] | None = None) -> pd.DataFrame | None:
    if not path.exists():
        return None
    try:
        return pd.read_parquet(path, columns=columns)
    except Exception as err:  # pyarrow raises several types for a broken file
        raise RecordingError(f"{path}: not a readable Parquet table ({err.__class__.__name__}); re-run ingest") from None


def run(params: Any, *, progress: bool | None = None, log_mlflow: bool = True) -> dict[str, Any]:
    """Label, measure, draw, write. Returns the report."""
    import cv2

    from contactguard.vision.figure import render
    from contactguard.vision.labels import iter_frame_batches, label_frames
    from contactguard.vision.quality import measure

    cfg = params.vision
    cv2.setNumThreads(1)  # one core per process, so frames_per_s_per_worker is one core's
    sessions = read_sessions(paths.SESSIONS)
    total, batches = iter_frame_batches(paths.FRAMES)
    t0 = time.perf_counter()
    labels = label_frames(batches, cfg, total=total, progress=progress, source=str(paths.FRAMES), workers=cfg.workers)
    elapsed = time.perf_counter() - t0
    write_table_atomically(labels, paths.LABELS)

    gt = read_optional_table(paths.GROUND_TRUTH, ["session_id", "t_ns", "contact", "contact_s_m"])
    quality = measure(labels, sessions, gt, cfg.px_per_mm)
    picked = _figure_rows(labels, cfg.figure_frames)
    figure = render(picked, labels, cfg, FIGURE) if len(picked) else None

    report: dict[str, Any] = {
        "frames": int(len(labels)),
        "valid_frames": int(labels["valid"].sum()),
        "collision_frames": int(labels["collision"].sum()),
        "frames_per_s": len(labels) / elapsed if elapsed > 0 else None,
        "frames_per_s_per_worker": len(labels) / elapsed / cfg.workers if elapsed > 0 else None,
        "labelling_time_s": elapsed,
        "sessions": int(labels["session_id"].nunique()),
        **quality,
        "figure": str(figure) if figure else None,
    }
    write_report_atomically(report, paths.LABEL_REPORT, paths.TIMINGS)
    if log_mlflow:
        _log(params, report, figure)
    return report


def _figure_rows(labels: pd.DataFrame, n: int) -> pd.DataFrame:
    """The frames the figure needs, read back from frames.parquet (only their session)."""
    from contactguard.vision.figure import pick_frames

    clear, hit = pick_frames(labels, n)
    wanted = pd.concat([clear, hit])
    if wanted.empty:
        return wanted
    sid = str(wanted["session_id"].iloc[0])
    frames = pd.read_parquet(paths.FRAMES, columns=["session_id", "frame_index", "data"], filters=[("session_id", "==", sid)])
    return frames[frames["frame_index"].isin(wanted["frame_index"])]


def _log(params: Any, report: dict[str, Any], figure: Path | None) -> None:
    import mlflow

    from contactguard.tracking.runs import stage_run

    with stage_run(params.mlflow, "label", params={"vision": params.vision.model_dump()}):
        metrics = {
            k: float(v)
            for k, v in report.items()
            if k in ("frames", "valid_frames", "collision_frames", "frames_per_s", "agreement_with_ground_truth") and v is not None
        }
        loc = report["location"]
        if loc["n"]:
            metrics["location_median_abs_mm"] = loc["median_abs_mm"]
            metrics["location_p90_abs_mm"] = loc["p90_abs_mm"]
        lag = report["lag_frames"]["all"]
        if lag["n"]:
            metrics["lag_mean_frames"] = lag["mean_frames"]
            metrics["lag_max_abs_frames"] = lag["max_abs_frames"]
        mlflow.log_metrics(metrics)
        mlflow.log_artifact(str(paths.LABEL_REPORT))
        if figure is not None:
            mlflow.log_artifact(str(figure), artifact_path="figures")


def main() -> None:
    params = load_params()
    report = run(params)
    agreement = report["agreement_with_ground_truth"]
    shown = "n/a" if agreement is None else f"{agreement:.4f}"
    rate = report["frames_per_s"] or 0.0
    loc = report["location"]
    where = f"; contact location error median {loc['median_abs_mm']:.2f} mm, p90 {loc['p90_abs_mm']:.2f} mm" if loc["n"] else ""
    print(
        f"labelled {report['frames']} frames ({report['collision_frames']} collision) at "
        f"{rate:.0f} frames/s; agreement with ground truth {shown}{where}; wrote {paths.LABELS}",
        flush=True,
    )
