"""The tune stage: reports/tune/<library>.json in the contract's shape, the
paper's Table 1 as markdown, Fig. 3's learning curves, and MLflow runs: a
parent per library with the chosen params, a nested child per configuration."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest
import yaml

from contactguard import paths, training
from contactguard.errors import ConfigError, DatasetError
from contactguard.io import split_timings
from contactguard.stages import tune_table
from contactguard.tuning.data import load_offline, read_spec

from support.params import ROOT, stage_params


def test_tune_report_has_the_contract_keys_and_both_cvs(project: Path, offline) -> None:
    p = stage_params()
    out = training.tune(p, "xgboost", offline, log_mlflow=False)
    report = json.loads(paths.tune_report("xgboost").read_text())
    # the report DVC tracks is the returned one without its timings, which go to reports/timings/tune/
    kept, times = split_timings(json.loads(json.dumps(out)))
    assert report == kept and "wall_time_s" not in report and "fit_time_s" not in report["chosen"]
    assert json.loads((paths.TIMINGS / "tune" / "xgboost.json").read_text()) == times and times["chosen"]["fit_time_s"] > 0
    assert report["library"] == "xgboost" and report["select_by"] == "grouped"
    chosen = report["chosen"]
    assert set(chosen["params"]) == {"n_estimators", "max_depth", "learning_rate", "max_features", "subsample"}
    for kind in ("grouped", "kfold"):
        assert 0.5 < chosen[kind]["mean"] <= 1.0 and chosen[kind]["std"] >= 0
    # the chosen row is the table's best by the selecting CV
    table = report["table"]
    assert len(table) == 4 and len(report["stage1"]) == 2
    assert chosen["params"] in [r["params"] for r in table]
    assert chosen["grouped"]["mean"] == max(r["grouped"]["mean"] for r in table)
    assert all(len(r["grouped"]["folds"]) == 4 and len(r["kfold"]["folds"]) == 4 for r in table)
    assert report["data"]["rows_tuned"] == 900 and report["data"]["rows_total"] == 1600
    md = (paths.TUNE_REPORTS / "xgboost.md").read_text()
    assert "k-fold mean accuracy" in md and "leave-one-placement-out mean accuracy (%) (selects)" in md
    assert "**" in md  # the chosen configuration in bold


def test_learning_curves_are_written_for_dvc_plots(project: Path, offline) -> None:
    p = stage_params()
    out = training.tune(p, "lightgbm", offline, log_mlflow=False)
    curves = pd.read_csv(paths.curves_csv("lightgbm"))
    n_iter = out["chosen"]["params"]["n_estimators"]
    assert list(curves["iteration"]) == list(range(1, n_iter + 1))
    assert set(curves.columns) == {"iteration", "lr1_ss1", "lr0.3_ss1", "lr1_ss0.5", "lr0.3_ss0.5"}
    assert (curves.drop(columns="iteration") > 0).all().all()
    # boosting lowers the held-out loss from its first iteration
    assert curves["lr0.3_ss1"].iloc[-1] < curves["lr0.3_ss1"].iloc[0]
    assert paths.curves_png("lightgbm").read_bytes().startswith(b"\x89PNG")


def test_select_by_kfold_chooses_by_kfold(project: Path, offline) -> None:
    p = stage_params()
    p.cv = p.cv.model_copy(update={"select_by": "kfold"})
    out = training.tune(p, "lightgbm", offline, log_mlflow=False)
    assert out["select_by"] == "kfold"
    assert out["chosen"]["kfold"]["mean"] == max(r["kfold"]["mean"] for r in out["table"])


def test_combined_table_lists_every_tuned_library(project: Path, offline) -> None:
    p = stage_params(
        stage1={"n_estimators": [8], "max_depth": [2]},
        stage2={"learning_rate": [0.3], "max_features": ["all"], "subsample": [1.0, 0.5]},
        curves={"enabled": False, "learning_rates": [1.0], "subsamples": [1.0]},
    )
    hist = None
    for lib in ("lightgbm", "sklearn_hist"):
        hist = training.tune(p, lib, offline, log_mlflow=False)
    # the tune_table stage, on a project whose model.libraries are the two
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    params["model"]["libraries"] = ["sklearn_hist", "lightgbm"]
    (project / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    tune_table.main()
    table = paths.TUNE_TABLE.read_text()
    assert "| lightgbm |" in table and "| sklearn_hist |" in table
    # hist has no row bagging: subsample 1 and 0.5 are the same model, and the report says so
    assert "has no row subsampling" in table
    a, b = hist["table"]
    assert a["grouped"]["folds"] == b["grouped"]["folds"]


def test_mlflow_parent_and_one_child_per_configuration(project: Path, offline) -> None:
    import mlflow

    p = stage_params(curves={"enabled": True, "learning_rates": [1.0], "subsamples": [1.0]})
    out = training.tune(p, "lightgbm", offline, log_mlflow=True)
    exp = mlflow.get_experiment_by_name(p.mlflow.experiment)
    runs = mlflow.search_runs([exp.experiment_id], output_format="list")
    parents = [r for r in runs if "mlflow.parentRunId" not in r.data.tags]
    children = [r for r in runs if "mlflow.parentRunId" in r.data.tags]
    assert len(parents) == 1 and len(children) == 2 + 4
    parent = parents[0]
    assert parent.data.params["chosen.learning_rate"] == str(out["chosen"]["params"]["learning_rate"])
    assert parent.data.metrics["cv_score"] == pytest.approx(out["chosen"]["grouped"]["mean"])
    assert {c.data.tags["mlflow.parentRunId"] for c in children} == {parent.info.run_id}
    child = children[0]
    assert {"kfold_mean", "grouped_mean", "grouped_std", "fit_time_s"} <= child.data.metrics.keys()
    history = mlflow.tracking.MlflowClient().get_metric_history(child.info.run_id, "grouped_fold_accuracy")
    assert len(history) == 4
    artifacts = {a.path for a in mlflow.tracking.MlflowClient().list_artifacts(parent.info.run_id)}
    assert {"lightgbm.json", "learning_curves_lightgbm.png"} <= artifacts
    # the chosen configuration's child says so
    (chosen,) = [c for c in children if c.data.tags.get("chosen") == "true"]
    assert chosen.data.params["learning_rate"] == str(out["chosen"]["params"]["learning_rate"])
    assert chosen.data.params["n_estimators"] == str(out["chosen"]["params"]["n_estimators"])


def test_learning_curves_are_step_metrics_on_the_tune_run(project: Path, offline) -> None:
    import mlflow

    p = stage_params(curves={"enabled": True, "learning_rates": [1.0, 0.3], "subsamples": [1.0]})
    training.tune(p, "lightgbm", offline, log_mlflow=True)
    curves = pd.read_csv(paths.curves_csv("lightgbm"))
    exp = mlflow.get_experiment_by_name(p.mlflow.experiment)
    (parent,) = [r for r in mlflow.search_runs([exp.experiment_id], output_format="list") if "mlflow.parentRunId" not in r.data.tags]
    client = mlflow.tracking.MlflowClient()
    for series in ("lr1_ss1", "lr0.3_ss1"):
        history = sorted(client.get_metric_history(parent.info.run_id, f"held_out_log_loss/{series}"), key=lambda m: m.step)
        # one point per boosting iteration, the values the csv for dvc plots holds
        assert [m.step for m in history] == list(curves["iteration"])
        assert [m.value for m in history] == pytest.approx(list(curves[series]), rel=1e-5)


def test_ground_truth_and_clock_can_never_be_features(tmp_path: Path, offline_frame) -> None:
    df, spec = offline_frame
    bad = tmp_path / "dataset.json"
    bad.write_text(json.dumps(spec | {"feature_columns": [*spec["feature_columns"], "gt_contact"]}))
    with pytest.raises(DatasetError, match="gt_contact"):
        read_spec(bad)
    df.to_parquet(tmp_path / "offline.parquet")
    (tmp_path / "dataset.json").write_text(json.dumps(spec))
    data = load_offline(tmp_path / "offline.parquet")
    assert data.X.shape == (len(df), len(spec["feature_columns"])) and len(data.data_hash) == 64


def test_missing_dataset_and_unknown_library_say_what_to_do(project: Path, offline) -> None:
    with pytest.raises(DatasetError, match="offline.parquet: not found; run 'dvc repro align'"):
        load_offline(project / "data/processed/offline.parquet")
    with pytest.raises(ConfigError, match="'xgboost' is not in model.libraries"):
        training.tune(stage_params(["lightgbm"]), "xgboost", offline, log_mlflow=False)
