"""The train stage's body: fit the chosen configuration on all offline data and
write ``models/<library>/`` (docs/architecture.md).

The folder holds the native model (sklearn via skops, XGBoost UBJ, LightGBM
text), ``model.onnx`` (float32 "input" [N, F] -> "probabilities" [N, 2]) whose
probabilities match the native model's within 1e-5 on the offline data (else
training fails, naming the library), and ``metadata.json`` with the hysteresis
thresholds chosen from out-of-fold (grouped) probabilities of the chosen
configuration.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from contactguard import paths
from contactguard.artifact import ONNX_FILE, METADATA_FILE, ModelMetadata, read_metadata, write_model
from contactguard.errors import ModelError
from contactguard.evaluation.evaluate import out_of_fold_metrics
from contactguard.evaluation.intervals import flat_bounds
from contactguard.learners import build, get_learner
from contactguard.learners.base import Knobs, Learner
from contactguard.learners.regressor import merge_outputs
from contactguard.learners.onnx_export import PARITY_ATOL, check_parity, onnx_proba
from contactguard.training.params import StageParams, check_library
from contactguard.training.regression import fit_targets
from contactguard.training.search import read_tune_report
from contactguard.training.thresholds import choose as choose_thresholds
from contactguard.tuning.cv import grouped
from contactguard.tuning.data import OfflineData, sample_rows

OOF_LOGGED = ("balanced_accuracy", "false_alarms_per_min", "missed_share", "latency_median_ms", "latency_p95_ms")


def out_of_fold_proba(library: str, knobs: Knobs, data: OfflineData, params: StageParams) -> np.ndarray:
    """Probabilities of each row of ``data`` from a model that did not see its placement."""
    from joblib import Parallel, delayed

    folds = grouped(data.groups, params.cv)

    def held_out(tr: np.ndarray, te: np.ndarray) -> np.ndarray:
        learner = build(library, knobs, seed=params.seed, n_threads=params.model.n_threads)
        return learner.fit(data.X[tr], data.y[tr]).predict_proba(data.X[te])

    # one fit per held-out group, tune.local_workers at a time (threads: the
    # libraries release the GIL while building trees); each fit is seeded, so
    # the probabilities do not depend on the order
    results = Parallel(n_jobs=params.tune.local_workers, prefer="threads")(delayed(held_out)(tr, te) for tr, te in folds.splits)
    p = np.full(len(data.y), np.nan)
    for (_, te), p_te in zip(folds.splits, results, strict=True):
        p[te] = p_te
    return p


def fit_model(params: StageParams, library: str, data: OfflineData, report: dict[str, Any], target: Path) -> tuple[Learner, dict[str, Any]]:
    """Fit, export, check and write the model folder at ``target``; return the learner and metadata."""
    knobs = Knobs.from_dict(report["chosen"]["params"])
    oof = data.subset(sample_rows(len(data.y), params.model.oof_max_rows, params.seed))
    p_oof = out_of_fold_proba(library, knobs, oof, params)
    oof_accuracy = float(np.mean((p_oof >= 0.5) == oof.y))
    # events (the threshold rule's and the gates' figures) need every sample of a session in time order
    whole = len(oof.y) == len(data.y) and oof.sessions is not None and oof.t_ns is not None
    thresholds = choose_thresholds(
        params.model, params.evaluate.events, oof.y, p_oof, oof.sessions if whole else None, oof.t_ns if whole else None,
        oof.groups,
    )
    oof_metrics = (
        out_of_fold_metrics(
            oof.sessions, oof.t_ns, oof.y, p_oof, thresholds, params.evaluate, oof.gt_contact, oof.groups,
            (oof.targets or {}).get("gt_force_n"),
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
    # location and force regressors join the classifier's graph: one model.onnx
    fitted = fit_targets(library, data, params.model.regression, params.seed, params.model.n_threads, workers=params.tune.local_workers)
    if fitted:
        onnx_model = merge_outputs(onnx_model, {f.name: f.onnx for f in fitted})
        # the merged graph computes the same probabilities and values (on the
        # regressors' wider input where they read inputs of their own)
        check_parity(library, native_p, onnx_proba(onnx_model, data.X_targets))

    select_by = report.get("select_by", params.cv.select_by)
    metadata = ModelMetadata(
        library=library,
        feature_columns=data.feature_columns,
        # the regressors' own inputs, after the classifier's in model.onnx's input ([] for none)
        regressor_columns=data.regressor_columns if fitted else [],
        channel_names=list(data.spec.get("channel_names", [])),
        features=data.spec.get("features"),
        params=knobs.to_dict(),
        native_params=learner.native_params(data.X.shape[1]),
        seed=params.seed,
        data_hash=data.data_hash,
        n_train=int(len(data.y)),
        fit_time_s=None,  # a timing, not a property of the model: MLflow and the return value only
        onnx_file=ONNX_FILE,
        onnx_max_abs_diff=max_diff,
        onnx_parity_atol=PARITY_ATOL,
        thresholds=thresholds.to_dict(),
        wavelength_range_nm=data.spec.get("wavelength_range_nm"),
        targets={f.name: f.info for f in fitted},
        cv={
            "select_by": select_by,
            "score": report["chosen"][select_by]["mean"],
            "grouped": {k: report["chosen"]["grouped"][k] for k in ("mean", "std")},
            "kfold": {k: report["chosen"]["kfold"][k] for k in ("mean", "std")},
            "oof_grouped_accuracy": oof_accuracy,
            "oof_rows": int(len(oof.y)),
            # null when model.oof_max_rows subsamples (no whole sessions to cut events from)
            "out_of_fold": oof_metrics,
        },
    )
    written = write_model(target, onnx_model.SerializeToString(), metadata, native=learner.save)
    # the same data and params write the same folder (dvc.lock unchanged); this run's fit time rides along
    return learner, written.to_dict() | {"fit_time_s": fit_time, "target_times_s": {f.name: f.seconds for f in fitted}}


def train(params: StageParams, library: str, data: OfflineData, log_mlflow: bool = True, report_path: Path | None = None) -> dict[str, Any]:
    """Train ``library`` with its tuned configuration into ``models/<library>/``; return the metadata."""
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
            | {f"{name}_{k}": v for name, t in metadata["target_times_s"].items() for k, v in t.items()}
            | {
                f"{name}_oof_{k}": v
                for name, t in metadata["targets"].items()
                for k, v in t["cv"]["chosen"].items()
                if k != "n" and v is not None
            }
        )
        mlflow.set_tags(
            {
                "data_hash": metadata["data_hash"],
                "onnx_sha256": metadata["onnx_sha256"],
                "mlflow.note.content": (
                    f"{library} fitted on every offline session with the configuration chosen by tune-{library}; "
                    f"oof_* metrics are out of fold ({metadata['cv']['select_by']} CV). Its unseen-session "
                    f"figures are on the evaluate-{library} run of the same pipeline."
                ),
            }
            # which configuration each regressor kept ("the baseline alone" or the trees' label)
            | {f"{name}.chosen": str(t["cv"].get("chosen_label", "")) for name, t in metadata["targets"].items()}
        )
        learner.log_mlflow(target, data.X[:5])
        # the ONNX model the evaluate stage registers, logged here so that the
        # version's source run is this training run (tracking.registry.register_trained)
        from contactguard import artifact

        loaded = artifact.load(target, n_threads=params.model.n_threads)
        artifact.log_onnx_model(loaded, (data.X_targets if loaded.regressor_columns else data.X)[:5])
        for name in (METADATA_FILE, metadata["native_file"], ONNX_FILE):
            mlflow.log_artifact(str(target / name), artifact_path="model_dir")
    return metadata


class NativeModel:
    """A trained model folder read back through its native file (not ONNX)."""

    def __init__(self, learner: Learner, metadata: ModelMetadata, model_dir: Path) -> None:
        self.learner = learner
        self.metadata = metadata
        self.model_dir = model_dir

    @property
    def library(self) -> str:
        return self.metadata.library

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """Collision probability, float64 shape (n,), for features (n, F) in
        ``metadata.feature_columns`` order."""
        return self.learner.predict_proba(X)

    def __repr__(self) -> str:
        return f"NativeModel({self.library!r}, {self.model_dir})"


def load_native(model_dir: str | Path, n_threads: int = 1) -> NativeModel:
    """The native model of ``models/<library>/`` (to compare with its ONNX export)."""
    d = Path(model_dir)
    meta = read_metadata(d)
    if not meta.native_file:
        raise ModelError(f"{d / METADATA_FILE}: names no native_file; retrain the model")
    learner = get_learner(meta.library).load(d / meta.native_file, knobs=Knobs.from_dict(meta.params), n_threads=n_threads)
    if learner.n_features != len(meta.feature_columns):
        raise ModelError(
            f"{d}: the native model takes {learner.n_features} features but metadata.json lists "
            f"{len(meta.feature_columns)}; retrain the model"
        )
    return NativeModel(learner, meta, d)
