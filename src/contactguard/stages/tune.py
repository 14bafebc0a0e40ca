"""``contactguard stage tune --library LIB``: the paper's search for one library.

Reads data/processed/offline.parquet and dataset.json; writes
reports/tune/<library>.json (the chosen configuration and the full table,
k-fold and grouped side by side), reports/tune/<library>.md (the table in
the layout of the paper's Table 1), reports/plots/tune/<library>_learning_curves.{csv,png}
(Fig. 3), and rebuilds reports/tune/table.md from every tune JSON present.
MLflow: a parent run per library, one nested run per configuration.
"""

from __future__ import annotations

import platform
from pathlib import Path
from typing import Any, Protocol

from contactguard import paths
from contactguard.config import MlflowConfig, load_params
from contactguard.errors import ConfigError
from contactguard.evaluation.config import EvaluateConfig
from contactguard.io import atomic_path, write_json_atomically, write_text_atomically
from contactguard.tuning import report as tune_report
from contactguard.tuning.backends import executor
from contactguard.tuning.curves import figure, learning_curves
from contactguard.tuning.cv import make_folds
from contactguard.tuning.data import OfflineData, load_offline, sample_rows
from contactguard.learners.config import ModelConfig
from contactguard.tuning.config import CVConfig, TuneConfig
from contactguard.tuning.search import ConfigResult, two_stage_search

DATASET_JSON = paths.PROCESSED / "dataset.json"
CURVES_DIR = paths.PLOTS / "tune"


class StageParams(Protocol):
    """The sections of ``params.yaml`` that tune and train read (``Params`` has them)."""

    seed: int
    mlflow: MlflowConfig
    cv: CVConfig
    model: ModelConfig
    tune: TuneConfig
    evaluate: EvaluateConfig  # train: the events and sample threshold of the out-of-fold figures


def curves_csv(library: str) -> Path:
    return CURVES_DIR / f"{library}_learning_curves.csv"


def curves_png(library: str) -> Path:
    return CURVES_DIR / f"{library}_learning_curves.png"


def check_library(params: StageParams, library: str) -> None:
    if library not in params.model.libraries:
        raise ConfigError(f"library {library!r} is not in model.libraries ({', '.join(params.model.libraries)})")


def _notes(library: str, params: StageParams) -> list[str]:
    notes = []
    if library == "sklearn_hist" and any(s < 1 for s in params.tune.stage2.subsample):
        notes.append(
            "HistGradientBoostingClassifier has no row subsampling: configurations that differ "
            "only in subsample are the same model (and score the same)."
        )
    return notes


def run(params: StageParams, library: str, data: OfflineData, log_mlflow: bool = True) -> dict[str, Any]:
    """Tune ``library`` on ``data``; write the reports; return the tune JSON."""
    import mlflow

    from contactguard.tracking.runs import stage_run

    check_library(params, library)
    seed, n_threads = params.seed, params.model.n_threads
    rows = sample_rows(len(data.y), params.tune.max_rows, seed)
    tuned = data.subset(rows)
    folds = make_folds(tuned.groups, params.cv, seed)
    select_by = params.cv.select_by

    context = {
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
        "seed": seed,
        "n_threads": n_threads,
        "machine": platform.machine(),
        "notes": _notes(library, params),
    }

    def log_child(r: ConfigResult) -> None:
        if not log_mlflow:
            return
        with stage_run(
            params.mlflow,
            "tune",
            params={"stage": r.stage, **r.knobs.to_dict()},
            run_name=f"{library}-s{r.stage}-{r.knobs.label()}",
            nested=True,
            tags={"library": library},
        ):
            metrics: dict[str, float] = {"fit_time_s": r.fit_time_s, "cv_time_s": r.cv_time_s}
            for kind, s in r.scores.items():
                metrics |= {f"{kind}_mean": s.mean, f"{kind}_std": s.std, f"{kind}_log_loss": float(sum(s.log_loss) / len(s.log_loss))}
                for i, acc in enumerate(s.folds):
                    mlflow.log_metric(f"{kind}_fold_accuracy", acc, step=i)
            mlflow.log_metrics(metrics)

    def search() -> dict[str, Any]:
        with executor(params.tune, tuned.X, tuned.y, folds) as ex:
            result = two_stage_search(
                library,
                folds,
                ex,
                params.tune.stage1,
                params.tune.stage2,
                select_by,
                seed,
                n_threads,
                on_result=log_child,
            )
        out = tune_report.search_report(result, **context)
        curves = None
        if params.tune.curves.enabled:
            # held out: the first fold of the selecting cross-validation
            held = folds[select_by].held_out[0]
            curves = learning_curves(
                library, tuned.X, tuned.y, folds[select_by].splits[0], result.chosen.knobs, params.tune.curves, seed, n_threads
            )
            with atomic_path(curves_csv(library)) as tmp:
                curves.to_csv(tmp, index=False, float_format="%.6g")
            fig = figure(curves, library, params.tune.curves, f"{select_by}, {held} held out")
            with atomic_path(curves_png(library)) as tmp:
                fig.savefig(tmp, format="png", dpi=110)
            out["learning_curves"] = {"csv": str(curves_csv(library)), "png": str(curves_png(library)), "held_out": held}
            if log_mlflow:
                mlflow.log_figure(fig, f"learning_curves_{library}.png")
            import matplotlib.pyplot as plt

            plt.close(fig)
        write_json_atomically(out, paths.tune_report(library))
        write_text_atomically(tune_report.library_markdown(out) + "\n", paths.TUNE_REPORTS / f"{library}.md")
        tune_report.write_combined_table(paths.TUNE_REPORTS)
        return out

    if not log_mlflow:
        return search()
    run_params = {
        "library": library,
        "seed": seed,
        "cv": params.cv.model_dump(),
        "tune": params.tune.model_dump(),
        "n_threads": n_threads,
        "rows_tuned": int(len(tuned.y)),
        "data_hash": data.data_hash,
    }
    with stage_run(params.mlflow, "tune", params=run_params, run_name=f"tune-{library}", tags={"library": library}):
        out = search()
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
        mlflow.log_artifact(str(paths.TUNE_REPORTS / f"{library}.md"))
        if "learning_curves" in out:
            mlflow.log_artifact(out["learning_curves"]["csv"])
    return out


def main(library: str) -> None:
    params = load_params()
    check_library(params, library)
    data = load_offline(paths.OFFLINE, DATASET_JSON)
    out = run(params, library, data)
    c = out["chosen"]
    print(
        f"tune {library}: chosen {c['params']} | k-fold {100 * c['kfold']['mean']:.2f} ± {100 * c['kfold']['std']:.2f} % | "
        f"grouped {100 * c['grouped']['mean']:.2f} ± {100 * c['grouped']['std']:.2f} % | {out['wall_time_s']:.1f} s"
    )
