"""``contactguard stage evaluate``: every trained model on every unseen session,
figures, reports/metrics.json (every figure), reports/summary_metrics.json
(DVC's metrics: the figures people compare), the registry (every model a version; the
winner champion or candidate) and the model card."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from contactguard import artifact, paths
from contactguard.config import load_params
from contactguard.errors import DatasetError
from contactguard.evaluation import plots
from contactguard.evaluation.evaluate import check_unseen, evaluate_model, label_quality
from contactguard.evaluation.location import error_by_arc_length, error_by_force, evaluate_targets
from contactguard.evaluation.location import figure as location_figure
from contactguard.evaluation.publish import decide, experiment_name, log_figures, numeric_metrics, register_results
from contactguard.evaluation.report import (
    LibraryResult,
    metrics_document,
    model_card,
    promotion_document,
    summary_metrics_document,
)
from contactguard.evaluation.selection import choose_winner, cv_gate_failures, gate_failures, out_of_fold_figures, read_cv_score
from contactguard.io import atomic_path, read_json, write_json_atomically, write_text_atomically
from contactguard.tracking import registry
from contactguard.tracking.runs import pipeline_label, stage_run


VISION_LOGGED = ("balanced_accuracy", "latency_median_ms", "missed_share", "false_alarms_per_min")


def _force_band(b: dict) -> str:
    """``0.2-0.5N``, or ``2+N`` for the open bin: error_by_force's keys."""
    return f"{b['force_lo_n']:g}+N" if b["force_hi_n"] is None else f"{b['force_lo_n']:g}-{b['force_hi_n']:g}N"


def _read_unseen() -> pd.DataFrame:
    if not paths.UNSEEN.exists():
        raise DatasetError(f"{paths.UNSEEN}: not found; build the dataset first ('dvc repro align')")
    table = pd.read_parquet(paths.UNSEEN)
    check_unseen(table, str(paths.UNSEEN))
    return table


def main() -> None:
    params = load_params()
    cfg = params.evaluate
    unseen = _read_unseen()
    dataset = read_json(paths.DATASET_JSON, DatasetError, "rerun 'dvc repro align'") if paths.DATASET_JSON.exists() else None

    models = {lib: artifact.load(paths.model_dir(lib), n_threads=params.model.n_threads) for lib in params.model.libraries}
    if dataset is not None:  # the unseen table's columns were built by this spec: a model trained on another is refused
        for model in models.values():
            artifact.check_dataset(model, dataset, str(paths.DATASET_JSON))
    results = []
    for lib, model in models.items():
        ev = evaluate_model(unseen, lib, model.probabilities, model.required_thresholds(), cfg)
        cv = read_cv_score(paths.tune_report(lib), lib)
        # this machine's fit time in tuning (reports/timings/tune/, not tracked): MLflow and
        # the tie-break only; the reports DVC tracks hold no timing
        timings = paths.TIMINGS / "tune" / f"{lib}.json"
        if timings.exists():
            fit = (read_json(timings).get("chosen") or {}).get("fit_time_s")
            if fit is not None:
                cv.report.setdefault("chosen", {})["fit_time_s"] = fit
        results.append(
            LibraryResult(
                ev, cv, model.metadata, gate_failures(ev.metrics, cfg.gates),
                cv_failures=cv_gate_failures(model.metadata, cfg.gates),
            )
        )
    eligible = {r.library for r in results if not r.cv_failures} if cfg.cv_gates else None
    winner = choose_winner(
        [r.cv for r in results],
        {r.library: r.fit_time_s if r.fit_time_s is not None else float("inf") for r in results},
        eligible,
        cfg.rank_by,
        {r.library: out_of_fold_figures(r.metadata) for r in results},
    ).library
    if eligible is not None:
        for r in results:
            if r.cv_failures:
                print(f"{r.library} may not win: out of fold, {'; '.join(r.cv_failures)}")
        if not eligible:
            print("no library passes the gates out of fold; the winner is the best cross-validated score")
    labels = label_quality(unseen, cfg)
    # where and how hard (the regressors inside each model.onnx)
    ordered = unseen.sort_values(["session_id", "t_ns"], kind="stable").reset_index(drop=True)
    located = {}
    for r in results:
        values = models[r.library].values(ordered)
        if values:
            r.evaluation.metrics["location"] = evaluate_targets(ordered, values, cfg)
            located[r.library] = values

    evals = [r.evaluation for r in results]
    curves = {ev.library: plots.roc_points(ev, cfg.roc_points) for ev in evals}
    with atomic_path(paths.EVALUATE_FIGURES) as fig_dir:
        fig_dir.mkdir(parents=True)
        for ev in evals:
            plots.timeline(ev, fig_dir / f"timeline_{ev.library}.png")
        plots.roc(evals, curves, fig_dir / "roc.png")
        plots.confusion(evals, cfg.sample_threshold, fig_dir / "confusion.png")
        plots.per_kind(evals, fig_dir / "per_kind.png")
        for r in results:
            if "location" in located.get(r.library, {}):
                s_mm = located[r.library]["location"]
                by_s = error_by_arc_length(ordered, s_mm, cfg.location.bin_mm, cfg.location.cm_length_mm)
                r.evaluation.metrics["location"]["error_by_arc_length"] = {
                    f"{b['s_lo_mm']:g}-{b['s_hi_mm']:g}mm": b for b in by_s
                }
                by_f = error_by_force(ordered, s_mm, cfg.location.force_bins_n)
                if by_f:
                    r.evaluation.metrics["location"]["error_by_force"] = {_force_band(b): b for b in by_f}
                decision = np.concatenate([tr.decision for tr in r.evaluation.traces])
                location_figure(r.library, ordered, s_mm, decision, by_s, fig_dir / f"location_{r.library}.png", cfg.location.cm_length_mm)
    with atomic_path(paths.ROC) as roc_dir:
        roc_dir.mkdir(parents=True)
        for lib, pts in curves.items():
            (roc_dir / f"{lib}.json").write_text(json.dumps(pts) + "\n")

    import mlflow

    name = params.mlflow.registered_model
    # each library's own figures (its timeline, its location) go on its own run
    own = ("timeline_", "location_")
    timelines = {ev.library: [p for p in (paths.EVALUATE_FIGURES / f"{k}{ev.library}.png" for k in own) if p.exists()] for ev in evals}
    with stage_run(
        params.mlflow, "evaluate", params={"evaluate": cfg.model_dump()}, run_name=f"evaluate · {pipeline_label()}"
    ) as run:
        client = registry.connect(mlflow.get_tracking_uri())
        register_results(params.mlflow, client, results, models, unseen, figures=timelines)
        decision = decide(client, name, results, winner, cfg.promote, experiment_name(), run.info.run_id, cfg.rank_by)
        doc = metrics_document(results, decision, labels)
        write_json_atomically(doc, paths.METRICS)
        write_json_atomically(summary_metrics_document(doc, decision), paths.SUMMARY_METRICS)
        write_json_atomically(promotion_document(decision, results, cfg), paths.PROMOTION)
        card_for = next(r for r in results if r.library == winner)
        write_text_atomically(
            model_card(card_for, results, decision, cfg, unseen, dataset, labels), paths.MODEL_CARD
        )
        # the camera labels against the ground truth, overall (the rest is in metrics.json)
        labelled = numeric_metrics(doc.get("vision_labels") or {}).items()
        mlflow.log_metrics(
            {f"vision_labels.{k}": v for k, v in labelled if k.removeprefix("overall.") in VISION_LOGGED}
            | {f"registry.{k}": v for k, v in numeric_metrics(doc.get("registry") or {}).items()}
        )
        mlflow.set_tags({"winner": winner, "decision": decision.alias, "winner_version": str(decision.winner_version)})
        # the figures that compare the libraries
        log_figures([f for f in sorted(paths.EVALUATE_FIGURES.glob("*.png")) if not f.name.startswith(own)])
        mlflow.log_artifacts(str(paths.ROC), "plots/roc")
        for path in (paths.METRICS, paths.SUMMARY_METRICS, paths.PROMOTION, paths.MODEL_CARD):
            mlflow.log_artifact(str(path))
    print(decision.message)
