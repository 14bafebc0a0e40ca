"""``contactguard stage train --library LIB``: fit the chosen configuration on
all offline data and write ``models/<library>/``.

The folder (docs/architecture.md): the native model (sklearn via skops,
XGBoost UBJ, LightGBM text), ``model.onnx`` (float32 "input" [N, F] ->
"probabilities" [N, 2]) whose probabilities match the native model's within
1e-5 on the offline data (else the stage fails, naming the library), and
``metadata.json`` with the hysteresis thresholds chosen from out-of-fold
(grouped) probabilities of the chosen configuration.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from contactguard import paths
from contactguard.config import load_params
from contactguard.decision import choose_thresholds
from contactguard.errors import ModelError
from contactguard.evaluation.evaluate import out_of_fold_metrics
from contactguard.evaluation.intervals import flat_bounds
from contactguard.io import atomic_path, sha256_file, write_json_atomically
from contactguard.learners import METADATA_FILE, ONNX_FILE, build
from contactguard.learners.base import Knobs, Learner
from contactguard.learners.onnx_export import PARITY_ATOL, check_parity, onnx_proba
from contactguard.stages.tune import DATASET_JSON, StageParams, check_library
from contactguard.tuning.cv import grouped
from contactguard.tuning.data import OfflineData, load_offline, sample_rows


OOF_LOGGED = ("balanced_accuracy", "false_alarms_per_min", "missed_share", "latency_median_ms", "latency_p95_ms")


def read_tune_report(library: str, path: Path | None = None) -> dict[str, Any]:
    p = path or paths.tune_report(library)
    if not p.exists():
        raise ModelError(f"{p}: not found; run 'contactguard stage tune --library {library}' first")
    try:
        report = json.loads(p.read_text())
    except json.JSONDecodeError as err:
        raise ModelError(f"{p}: not valid JSON ({err.msg}, line {err.lineno}); rerun the tune stage") from None
    if report.get("library") != library or "params" not in report.get("chosen", {}):
        raise ModelError(f"{p}: not a tune report of {library} (expected 'library' and 'chosen.params'); rerun the tune stage")
    return report  # type: ignore[no-any-return]


def out_of_fold_proba(library: str, knobs: Knobs, data: OfflineData, params: StageParams) -> np.ndarray:
    """Probabilities of each row of ``data`` from a model that did not see its placement."""
    folds = grouped(data.groups, params.cv)
    p = np.full(len(data.y), np.nan)
    for tr, te in folds.splits:
        learner = build(library, knobs, seed=params.seed, n_threads=params.model.n_threads)
        p[te] = learner.fit(data.X[tr], data.y[tr]).predict_proba(data.X[te])
    return p


def fit_model(params: StageParams, library: str, data: OfflineData, report: dict[str, Any], target: Path) -> tuple[Learner, dict[str, Any]]:
    """Fit, export, check and write the model folder at ``target``; return the learner and metadata."""
    knobs = Knobs.from_dict(report["chosen"]["params"])
    oof = data.subset(sample_rows(len(data.y), params.model.oof_max_rows, params.seed))
    p_oof = out_of_fold_proba(library, knobs, oof, params)
    m = params.model
    thresholds = choose_thresholds(
        oof.y, p_oof, gap=m.threshold_gap, prefer_on=m.threshold_prefer_on, j_tolerance=m.threshold_j_tolerance
    )
    oof_accuracy = float(np.mean((p_oof >= 0.5) == oof.y))
    # the gates' figures (events need every sample of a session in time order)
    whole = len(oof.y) == len(data.y) and oof.sessions is not None and oof.t_ns is not None
    oof_metrics = (
        out_of_fold_metrics(
            oof.sessions, oof.t_ns, oof.y, p_oof, thresholds, params.evaluate, oof.gt_contact, oof.groups
        )
        if whole
        else None
    )

    learner = build(library, knobs, seed=params.seed, n_threads=params.model.n_threads)
    t0 = time.perf_counter()
    learner.fit(data.X, data.y)
    fit_time = time.perf_counter() - t0

    onnx_model = learner.to_onnx()
    native_p = learner.predict_proba(data.X)
    max_diff = check_parity(library, native_p, onnx_proba(onnx_model, data.X))

    select_by = report.get("select_by", params.cv.select_by)
    with atomic_path(target) as tmp:
        tmp.mkdir(parents=True)
        native = learner.save(tmp)
        (tmp / ONNX_FILE).write_bytes(onnx_model.SerializeToString())
        metadata = {
            "library": library,
            "feature_columns": data.feature_columns,
            "channel_names": list(data.spec.get("channel_names", [])),
            "features": data.spec.get("features"),
            "params": knobs.to_dict(),
            "native_params": learner.native_params(data.X.shape[1]),
            "seed": params.seed,
            "data_hash": data.data_hash,
            "n_train": int(len(data.y)),
            "fit_time_s": fit_time,
            "native_file": native.name,
            "onnx_file": ONNX_FILE,
            "onnx_sha256": sha256_file(tmp / ONNX_FILE),
            "onnx_max_abs_diff": max_diff,
            "onnx_parity_atol": PARITY_ATOL,
            "thresholds": thresholds.to_dict(),
            "cv": {
                "select_by": select_by,
                "score": report["chosen"][select_by]["mean"],
                "grouped": {k: report["chosen"]["grouped"][k] for k in ("mean", "std")},
                "kfold": {k: report["chosen"]["kfold"][k] for k in ("mean", "std")},
                "oof_grouped_accuracy": oof_accuracy,
                "oof_rows": int(len(oof.y)),
                # null when model.oof_max_rows subsamples (no whole sessions to cut events from)
                "out_of_fold": oof_metrics,
            },
        }
        write_json_atomically(metadata, tmp / METADATA_FILE)
    return learner, metadata


def _log_native(learner: Learner, model_dir: Path, X_example: np.ndarray) -> None:
    """The native model through its MLflow flavour (no pickle), with a signature and an input example."""
    import importlib.metadata as md

    import mlflow
    from mlflow.models import infer_signature

    p_example = learner.predict_proba(X_example)
    signature = infer_signature(X_example, p_example)
    lib = learner.library
    if lib.startswith("sklearn"):
        from contactguard.learners import _skops

        mlflow.sklearn.log_model(
            learner.native_model,
            name="model",
            serialization_format="skops",
            skops_trusted_types=_skops.trusted_types(model_dir / learner.native_file),
            signature=infer_signature(X_example, learner.native_model.predict_proba(X_example)),
            input_example=X_example,
            pyfunc_predict_fn="predict_proba",
            pip_requirements=[f"scikit-learn=={md.version('scikit-learn')}", f"skops=={md.version('skops')}"],
        )
    elif lib == "xgboost":
        mlflow.xgboost.log_model(
            learner.native_model,
            name="model",
            model_format="ubj",
            signature=signature,
            input_example=X_example,
            pip_requirements=[f"xgboost=={__import__('xgboost').__version__}"],
        )
    elif lib == "lightgbm":
        mlflow.lightgbm.log_model(
            learner.native_model,
            name="model",
            signature=signature,
            input_example=X_example,
            pip_requirements=[f"lightgbm=={__import__('lightgbm').__version__}"],
        )
    else:  # pragma: no cover - every library above
        raise ModelError(f"{lib}: no MLflow flavour configured")


def run(params: StageParams, library: str, data: OfflineData, log_mlflow: bool = True, report_path: Path | None = None) -> dict[str, Any]:
    check_library(params, library)
    report = read_tune_report(library, report_path)
    target = paths.model_dir(library)
    if not log_mlflow:
        return fit_model(params, library, data, report, target)[1]

    import mlflow

    from contactguard.tracking.runs import stage_run

    with stage_run(
        params.mlflow,
        "train",
        params={"library": library, "seed": params.seed, "n_threads": params.model.n_threads, **report["chosen"]["params"]},
        run_name=f"train-{library}",
        tags={"library": library},
    ):
        learner, metadata = fit_model(params, library, data, report, target)
        mlflow.log_params({f"native.{k}": v for k, v in metadata["native_params"].items()})
        oof = metadata["cv"]["out_of_fold"] or {}
        mlflow.log_metrics(
            {f"oof_{k}": v for k, v in oof.items() if k in OOF_LOGGED}
            | flat_bounds(oof, OOF_LOGGED, prefix="oof_")
            | {
                "fit_time_s": metadata["fit_time_s"],
                "cv_score": metadata["cv"]["score"],
                "oof_grouped_accuracy": metadata["cv"]["oof_grouped_accuracy"],
                "onnx_max_abs_diff": metadata["onnx_max_abs_diff"],
                "threshold_on": metadata["thresholds"]["on"],
                "threshold_off": metadata["thresholds"]["off"],
            }
        )
        mlflow.set_tags({"data_hash": metadata["data_hash"], "onnx_sha256": metadata["onnx_sha256"]})
        _log_native(learner, target, data.X[:5])
        for name in (METADATA_FILE, metadata["native_file"], ONNX_FILE):
            mlflow.log_artifact(str(target / name), artifact_path="model_dir")
    return metadata


def main(library: str) -> None:
    params = load_params()
    check_library(params, library)
    data = load_offline(paths.OFFLINE, DATASET_JSON)
    meta = run(params, library, data)
    th = meta["thresholds"]
    print(
        f"train {library}: {meta['n_train']} rows in {meta['fit_time_s']:.2f} s | thresholds on {th['on']} off {th['off']} | "
        f"ONNX max |diff| {meta['onnx_max_abs_diff']:.2e} | {paths.model_dir(library)}"
    )
