"""The tune stage's body: the paper's two-stage search for one library, its
reports and learning curves, and reading the report back for train.

Writes reports/tune/<library>.json (the chosen configuration and the full
table, k-fold and grouped side by side), reports/tune/<library>.md (the table
in the layout of the paper's Table 1) and, when enabled,
reports/plots/tune/<library>_learning_curves.{csv,png} (Fig. 3). MLflow: a
parent run per library (the learning curves as step metrics
``held_out_log_loss/<series>``, step = boosting iteration), one nested run per
configuration, the chosen one tagged ``chosen=true``.
"""

from __future__ import annotations

import platform
from collections.abc import Callable
from pathlib import Path
from typing import Any

from contactguard import paths
from contactguard.errors import ModelError
from contactguard.io import atomic_path, read_json, split_timings, write_json_atomically, write_report_atomically, write_text_atomically
from contactguard.training.params import StageParams, check_library
from contactguard.tuning import report as tune_report
from contactguard.tuning.backends import executor
from contactguard.tuning.curves import figure, learning_curves, log_step_metrics
from contactguard.tuning.cv import make_folds
from contactguard.tuning.data import OfflineData, sample_rows
from contactguard.tuning.search import ConfigResult, two_stage_search


def read_tune_report(library: str, path: Path | None = None) -> dict[str, Any]:
    """``reports/tune/<library>.json``, checked to be that library's tune report."""
    p = path or paths.tune_report(library)
    report = read_json(p, ModelError, f"run 'contactguard stage tune --library {library}' first (or rerun the tune stage)")
    if not isinstance(report, dict) or report.get("library") != library or "params" not in report.get("chosen", {}):
        raise ModelError(f"{p}: not a tune report of {library} (expected 'library' and 'chosen.params'); rerun the tune stage")
    return report


def _notes(library: str, params: StageParams) -> list[str]:
    notes = []
    if library == "sklearn_hist" and any(s < 1 for s in params.tune.stage2.subsample):
        notes.append(
            "HistGradientBoostingClassifier has no row subsampling: configurations that differ "
            "only in subsample are the same model (and score the same)."
        )
    return notes


def _context(params: StageParams, library: str, data: OfflineData, tuned: OfflineData, folds: dict[str, Any]) -> dict[str, Any]:
    """What the tune report records besides the search itself."""
    return {
        "cv": {
            "k": params.cv.k,
            "shuffle": params.cv.shuffle,
            "group_folds": params.cv.group_folds,
            "n_kfold": len(folds["kfold"]),
            "n_grouped": len(folds["grouped"]),
            "held_out": list(folds["grouped"].held_out),
        },
        "data": {
            "path": str(data.path),
            "data_hash": data.data_hash,
            "rows_total": int(len(data.y)),
            "rows_tuned": int(len(tuned.y)),
            "n_features": int(data.X.shape[1]),
            "collision_fraction": float(tuned.y.mean()),
        },
        "backend": params.tune.backend,
        "seed": params.seed,
        "n_threads": params.model.n_threads,
        "machine": platform.machine(),
        "notes": _notes(library, params),
    }


def _child_logger(params: StageParams, library: str, run_ids: dict[tuple[int, str], str]) -> Callable[[ConfigResult], None]:
    """One nested MLflow run per configuration tried; ``run_ids[(stage, knobs label)]`` its id."""
    import mlflow

    from contactguard.tracking.runs import stage_run

    def log_child(r: ConfigResult) -> None:
        with stage_run(
            params.mlflow,
            "tune",
            params={"stage": r.stage, **r.knobs.to_dict()},
            run_name=f"{library}-s{r.stage}-{r.knobs.label()}",
            nested=True,
            tags={"library": library, "run_kind": "configuration"},
        ) as run:
            run_ids[(r.stage, r.knobs.label())] = run.info.run_id
            metrics: dict[str, float] = {"fit_time_s": r.fit_time_s, "cv_time_s": r.cv_time_s}
            for kind, s in r.scores.items():
                metrics |= {f"{kind}_mean": s.mean, f"{kind}_std": s.std, f"{kind}_log_loss": float(sum(s.log_loss) / len(s.log_loss))}
                for i, acc in enumerate(s.folds):
                    mlflow.log_metric(f"{kind}_fold_accuracy", acc, step=i)
            mlflow.log_metrics(metrics)

    return log_child


def _curves(params: StageParams, library: str, tuned: OfflineData, folds: dict[str, Any], result: Any, log_mlflow: bool) -> dict[str, Any]:
    """Fig. 3's learning curves of the chosen configuration, held out: the first
    fold of the selecting cross-validation; return the report's entry."""
    select_by = params.cv.select_by
    held = folds[select_by].held_out[0]
    curves = learning_curves(
        library, tuned.X, tuned.y, folds[select_by].splits[0], result.chosen.knobs, params.tune.curves, params.seed, params.model.n_threads
    )
    with atomic_path(paths.curves_csv(library)) as tmp:
        curves.to_csv(tmp, index=False, float_format="%.6g")
    fig = figure(curves, library, params.tune.curves, f"{select_by}, {held} held out")
    with atomic_path(paths.curves_png(library)) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    if log_mlflow:
        import mlflow

        mlflow.log_figure(fig, f"learning_curves_{library}.png")
        log_step_metrics(curves)
        mlflow.set_tag("learning_curves_held_out", f"{select_by} fold 1: {held}")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return {"csv": str(paths.curves_csv(library)), "png": str(paths.curves_png(library)), "held_out": held}


def _search(params: StageParams, library: str, data: OfflineData, log_mlflow: bool) -> dict[str, Any]:
    """Run the search and write the reports; return the tune JSON."""
    rows = sample_rows(len(data.y), params.tune.max_rows, params.seed)
    tuned = data.subset(rows)
    folds = make_folds(tuned.groups, params.cv, params.seed)
    child_runs: dict[tuple[int, str], str] = {}
    on_result = _child_logger(params, library, child_runs) if log_mlflow else None
    with executor(params.tune, tuned.X, tuned.y, folds) as ex:
        result = two_stage_search(
            library,
            folds,
            ex,
            params.tune.stage1,
            params.tune.stage2,
            params.cv.select_by,
            params.seed,
            params.model.n_threads,
            on_result=on_result,
        )
    chosen_run = child_runs.get((result.chosen.stage, result.chosen.knobs.label()))
    if chosen_run is not None:
        import mlflow

        mlflow.MlflowClient().set_tag(chosen_run, "chosen", "true")
    out = tune_report.search_report(result, **_context(params, library, data, tuned, folds))
    if params.tune.curves.enabled:
        out["learning_curves"] = _curves(params, library, tuned, folds, result, log_mlflow)
    # the reports DVC tracks hold no timing, so that a clone's rerun of tune (same
    # data, same choice) leaves them and dvc.lock as committed; the timings go to
    # reports/timings/tune/<library>.json and MLflow
    write_report_atomically(out, paths.tune_report(library), paths.TIMINGS / "tune")
    write_text_atomically(tune_report.library_markdown(split_timings(out)[0]) + "\n", paths.tune_markdown(library))
    return out


def tune(params: StageParams, library: str, data: OfflineData, log_mlflow: bool = True) -> dict[str, Any]:
    """Tune ``library`` on ``data``; write the reports; return the tune JSON."""
    check_library(params, library)
    if not log_mlflow:
        return _search(params, library, data, log_mlflow=False)

    import mlflow

    from contactguard.tracking.runs import stage_run

    select_by = params.cv.select_by
    run_params = {
        "library": library,
        "seed": params.seed,
        "cv": params.cv.model_dump(),
        "tune": params.tune.model_dump(),
        "n_threads": params.model.n_threads,
        "rows_tuned": int(len(sample_rows(len(data.y), params.tune.max_rows, params.seed))),
        "data_hash": data.data_hash,
    }
    with stage_run(params.mlflow, "tune", params=run_params, run_name=f"tune-{library}", tags={"library": library}):
        out = _search(params, library, data, log_mlflow=True)
        chosen = out["chosen"]
        mlflow.log_params({f"chosen.{k}": v for k, v in chosen["params"].items()})
        mlflow.log_metrics(
            {
                "cv_score": chosen[select_by]["mean"],
                "kfold_mean": chosen["kfold"]["mean"],
                "kfold_std": chosen["kfold"]["std"],
                "grouped_mean": chosen["grouped"]["mean"],
                "grouped_std": chosen["grouped"]["std"],
                "chosen_fit_time_s": chosen["fit_time_s"],
                "search_wall_time_s": out["wall_time_s"],
            }
        )
        mlflow.log_artifact(str(paths.tune_report(library)))
        mlflow.log_artifact(str(paths.tune_markdown(library)))
        if "learning_curves" in out:
            mlflow.log_artifact(out["learning_curves"]["csv"])
    return out
