"""What a user sees first in the MLflow UI: an experiment of model-training
runs (not the GenAI landing page), each run named and tagged with the
pipeline it belongs to."""

from __future__ import annotations

import pytest

from contactguard.tracking import runs
from contactguard.tracking.config import MlflowConfig


def test_the_experiment_is_created_as_model_training_with_a_description(registry_uri: str) -> None:
    import mlflow

    runs.configure(MlflowConfig(tracking_uri=registry_uri, experiment="cg-ui", registered_model="cg"))
    tags = mlflow.get_experiment_by_name("cg-ui").tags
    assert tags["mlflow.experimentKind"] == "custom_model_development"
    assert "tune-<library>" in tags["mlflow.note.content"]


def test_an_experiment_made_before_the_kind_tag_gets_it_and_a_chosen_kind_stays(registry_uri: str) -> None:
    import mlflow

    old = mlflow.create_experiment("cg-old")
    chosen = mlflow.create_experiment("cg-chosen", tags={"mlflow.experimentKind": "genai_development"})
    for name in ("cg-old", "cg-chosen"):
        runs.configure(MlflowConfig(tracking_uri=registry_uri, experiment=name, registered_model="cg"))
    client = mlflow.MlflowClient()
    assert client.get_experiment(old).tags["mlflow.experimentKind"] == "custom_model_development"
    assert client.get_experiment(chosen).tags["mlflow.experimentKind"] == "genai_development"


def test_runs_are_tagged_with_their_pipeline(registry_uri: str, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = MlflowConfig(tracking_uri=registry_uri, experiment="cg-ui", registered_model="cg")
    monkeypatch.setenv("DVC_EXP_NAME", "fewer-placements")
    with runs.stage_run(cfg, "train") as run:
        pass
    import mlflow

    tags = mlflow.get_run(run.info.run_id).data.tags
    assert tags["pipeline"] == "fewer-placements" and tags["dvc_stage"] == "train"
    monkeypatch.delenv("DVC_EXP_NAME")
    assert runs.pipeline_label("0123456789abcdef") == "git-0123456"
    assert runs.pipeline_label("") == "workspace"


def test_the_landing_url_opens_the_runs_table_with_the_key_metrics(registry_uri: str) -> None:
    import json

    import mlflow

    url = runs.landing_url("7", "http://localhost:5000/")
    assert url.startswith("http://localhost:5000/#/experiments/7/runs?")
    assert "workflowType=machine_learning" in url and f"viewStateShareKey={runs.VIEW_KEY}" in url
    # the view the address names is stored with the experiment, its columns the metrics people compare
    runs.configure(MlflowConfig(tracking_uri=registry_uri, experiment="cg-ui", registered_model="cg"))
    view = json.loads(mlflow.get_experiment_by_name("cg-ui").tags[f"mlflow.sharedViewState.{runs.VIEW_KEY}"])
    assert {"metrics.`cv_score`", "metrics.`unseen.balanced_accuracy`", "tags.`pipeline`"} <= set(view["selectedColumns"])
    assert view["groupBy"]["groupByKeys"] == [{"mode": "tag", "groupByData": "pipeline"}]


def test_the_landing_filter_keeps_stage_and_library_runs_and_leaves_out_configurations(registry_uri: str) -> None:
    import json

    import mlflow

    cfg = MlflowConfig(tracking_uri=registry_uri, experiment="cg-ui", registered_model="cg")
    with runs.stage_run(cfg, "tune", run_name="tune-x"):
        with runs.stage_run(cfg, "tune", run_name="x-s1", nested=True, tags={"run_kind": "configuration"}):
            pass
    with runs.stage_run(cfg, "evaluate", run_name="evaluate"):
        with runs.stage_run(cfg, "evaluate", run_name="evaluate-x", nested=True, tags={"run_kind": "library"}):
            pass
    exp = mlflow.get_experiment_by_name("cg-ui")
    view = json.loads(exp.tags[runs.VIEW_TAG])
    shown = mlflow.search_runs([exp.experiment_id], view["searchFilter"], output_format="list")
    assert sorted(r.info.run_name for r in shown) == ["evaluate", "evaluate-x", "tune-x"]


def test_a_store_with_an_older_view_gets_this_codes_view(registry_uri: str) -> None:
    import mlflow

    exp = mlflow.create_experiment("cg-stale", tags={runs.VIEW_TAG: '{"selectedColumns": []}'})
    runs.configure(MlflowConfig(tracking_uri=registry_uri, experiment="cg-stale", registered_model="cg"))
    assert mlflow.MlflowClient().get_experiment(exp).tags[runs.VIEW_TAG] == runs.landing_view()
