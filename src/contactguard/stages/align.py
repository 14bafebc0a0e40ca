"""``contactguard stage align``: FBG samples with their camera labels and features.

Reads data/interim/{sessions,fbg,ground_truth}.parquet (and motors.parquet
with align.features.actuation on) and
data/labels/labels.parquet; writes data/processed/{offline,unseen}.parquet,
data/processed/dataset.json, reports/align.json and reports/coverage.{json,md}. dataset.json's
"features" is the spec as fitted (with the reference wavelength align
estimated from the offline sessions, when it needed one); train copies it into
the model's metadata, so the runner computes the same numbers.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd

from contactguard import paths
from contactguard.config import load_params
from contactguard.errors import DatasetError, RecordingError
from contactguard.io import atomic_path, write_json_atomically, write_text_atomically
from contactguard.recordings.sessions_table import read_sessions


def _read(path: Path, what: str, columns: list[str] | None = None, required: bool = True) -> pd.DataFrame | None:
    if not path.exists():
        if required:
            raise DatasetError(f"{path}: not found; run 'contactguard stage {what}' first")
        return None
    try:
        return pd.read_parquet(path, columns=columns)
    except Exception as err:  # pyarrow raises several types for a broken file
        raise RecordingError(f"{path}: not a readable Parquet table ({err.__class__.__name__}); re-run '{what}'") from None


def run(params: Any, *, progress: bool | None = None, log_mlflow: bool = True) -> dict[str, Any]:
    from contactguard.dataset.align import build_dataset

    cfg = params.align
    sessions = read_sessions(paths.SESSIONS)
    fbg = _read(paths.FBG, "ingest")
    labels = _read(paths.LABELS, "label")
    gt = _read(paths.GROUND_TRUTH, "ingest", required=False)
    motors = _read(paths.MOTORS, "ingest", required=False) if cfg.features.actuation else None
    assert fbg is not None and labels is not None
    offline, unseen, meta, report = build_dataset(
        sessions, fbg, labels, gt, cfg, motors=motors, progress=progress, with_force=params.source.topics.force is not None
    )

    # the folder is one DVC output: write it whole, then swap it in
    with atomic_path(paths.PROCESSED) as tmp:
        tmp.mkdir(parents=True)
        offline.to_parquet(tmp / paths.OFFLINE.name, index=False)
        unseen.to_parquet(tmp / paths.UNSEEN.name, index=False)
        write_json_atomically(meta, tmp / paths.DATASET_JSON.name)
    report = {
        "offline_samples": int(len(offline)),
        "unseen_samples": int(len(unseen)),
        "offline_collision_fraction": float(offline["label"].mean()) if len(offline) else None,
        "unseen_collision_fraction": float(unseen["label"].mean()) if len(unseen) else None,
        "feature_columns": meta["feature_columns"],
        "force_label": meta["force_label"],
        **report,
    }
    write_json_atomically(report, paths.ALIGN_REPORT)
    _write_coverage(params, sessions, pd.concat([offline, unseen], ignore_index=True))
    if log_mlflow:
        _log(params, report)
    return report


def _write_coverage(params: Any, sessions: pd.DataFrame, table: pd.DataFrame) -> None:
    """reports/coverage.{json,md}: free and contact seconds per bin of motor bend (recordings without motors: none)."""
    from contactguard.dataset.coverage import bend_coverage, coverage_document, coverage_markdown, lever_arms_m

    motors = _read(paths.MOTORS, "ingest", required=False)
    if motors is None or motors.empty:
        return
    cov = bend_coverage(table, motors, lever_arms_m(sessions, params.sim.cables.lever_arm_mm * 1e-3))
    write_json_atomically(coverage_document(cov), paths.COVERAGE_JSON)
    write_text_atomically(coverage_markdown(cov), paths.COVERAGE_MD)


def _log(params: Any, report: dict[str, Any]) -> None:
    import mlflow

    from contactguard.tracking.runs import stage_run

    with stage_run(params.mlflow, "align", params={"align": params.align.model_dump(mode="json")}):
        metrics = {
            "labelled_fraction": report["labelled_fraction"],
            "offline_samples": report["offline_samples"],
            "unseen_samples": report["unseen_samples"],
            "dropped_samples": report["dropped_samples"],
        }
        err = report["offset_abs_error_ns"]["max"]
        if err is not None:
            metrics["offset_abs_error_max_ms"] = err / 1e6
        mlflow.log_metrics({k: float(v) for k, v in metrics.items()})
        mlflow.log_artifact(str(paths.ALIGN_REPORT))


def main() -> None:
    report = run(load_params())
    err = report["offset_abs_error_ns"]["max"]
    shown = "n/a" if err is None else f"{err / 1e6:.2f} ms"
    unused = report.get("actuation", {}).get("not_used")
    if unused:
        print(f"align.features.actuation_for regressors: not used, {unused}", flush=True)
    ref = report.get("reference_wavelength", {})
    if ref.get("source") == "fitted":
        print(f"reference wavelength fitted on {len(ref['sessions'])} offline session(s), first {ref['window_s']} s of each", flush=True)
    print(
        f"aligned {report['labelled_samples']} of {report['fbg_samples']} samples "
        f"({report['labelled_fraction']:.3f}); offline {report['offline_samples']}, unseen {report['unseen_samples']}; "
        f"worst offset error {shown}; wrote {paths.PROCESSED}",
        flush=True,
    )
