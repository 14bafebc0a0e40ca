"""MLflow runs tagged so that a DVC experiment and its runs can be matched.

Every run carries the git commit, the DVC stage and a ``pipeline`` tag: the
DVC experiment's name under ``dvc exp run``, else ``git-<short commit>``; the
evaluate runs put it in their names too, so two pipelines' runs are told apart
in the runs table. The experiment is created as a model-training experiment
(``mlflow.experimentKind``), and :func:`landing_url` is the UI's page that
opens on its runs.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
from pathlib import Path
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

from contactguard.tracking.config import MlflowConfig

# mlflow is imported lazily: it takes a second or two, which the CLI's --help
# and the online runner's start should not pay.


def git_commit() -> str | None:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True, timeout=10
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


# MLflow 3's experiment type: "custom_model_development" is model training (the
# runs table), "genai_development" GenAI (traces); the UI reads this tag.
EXPERIMENT_KIND_TAG = "mlflow.experimentKind"
MODEL_TRAINING = "custom_model_development"
EXPERIMENT_DESCRIPTION = (
    "contactguard: one run per DVC stage. tune-<library> holds the search (a child per "
    "configuration, held-out log-loss per boosting iteration as step metrics), train-<library> "
    "the model, evaluate · <pipeline> its unseen-session figures (a child per library). "
    "Tag 'pipeline' is the DVC experiment, or git-<commit> for a plain 'dvc repro'."
)


# The runs table's columns when opened by landing_url: MLflow 3.18 keeps a
# browser's column choice in its local storage (default: no metric at all) and
# loads a "shared view" from the experiment tag mlflow.sharedViewState.<key>
# when the address says viewStateShareKey=<key>.
VIEW_KEY = "contactguard-runs"
VIEW_TAG = f"mlflow.sharedViewState.{VIEW_KEY}"
VIEW_COLUMNS = (
    ("metrics", "cv_score"),
    ("metrics", "oof_balanced_accuracy"),
    ("metrics", "unseen.balanced_accuracy"),
    ("metrics", "unseen.false_alarms_per_min"),
    ("metrics", "unseen.missed_share"),
    ("metrics", "unseen.latency_p95_ms"),
    ("metrics", "fit_time_s"),
    ("tags", "pipeline"),
    ("attributes", "Models"),
)


# every run's "run_kind" tag: "stage" (one per DVC stage run), "library" (an
# evaluate run's child per library), "configuration" (a tune run's child per
# configuration tried); the landing view leaves the configurations out
RUN_KIND_TAG = "run_kind"


def landing_view() -> str:
    """The shared view's JSON: :data:`VIEW_COLUMNS`; the runs grouped by pipeline,
    newest first, without the tune configurations (a tune run's page lists them)."""
    import json

    return json.dumps(
        {
            "selectedColumns": [f"{kind}.`{key}`" for kind, key in VIEW_COLUMNS],
            "searchFilter": f"tags.{RUN_KIND_TAG} != 'configuration'",
            "orderByKey": "attributes.start_time",
            "orderByAsc": False,
            "groupBy": {"aggregateFunction": "average", "groupByKeys": [{"mode": "tag", "groupByData": "pipeline"}]},
        }
    )


def pipeline_label(commit: str | None = None) -> str:
    """Which pipeline a run belongs to: the DVC experiment, else the git commit (or "workspace")."""
    if os.environ.get("DVC_EXP_NAME"):
        return os.environ["DVC_EXP_NAME"]
    commit = commit if commit is not None else git_commit()
    return f"git-{commit[:7]}" if commit else "workspace"


def run_tags(stage: str | None = None) -> dict[str, str]:
    """Tags every run carries: git commit, pipeline, DVC experiment name and stage when present."""
    tags: dict[str, str] = {}
    commit = git_commit()
    if commit:
        tags["git_commit"] = commit
        tags["mlflow.source.git.commit"] = commit
    tags["pipeline"] = pipeline_label(commit)
    if os.environ.get("DVC_EXP_NAME"):
        tags["dvc_exp_name"] = os.environ["DVC_EXP_NAME"]
    dvc_stage = os.environ.get("DVC_STAGE") or stage
    if dvc_stage:
        tags["dvc_stage"] = dvc_stage
    return tags


def configure(cfg: MlflowConfig) -> str:
    """Point MLflow at the configured store (``MLFLOW_TRACKING_URI`` wins); return the URI."""
    import mlflow

    uri = cfg.resolved_tracking_uri()
    mlflow.set_tracking_uri(uri)
    mlflow.set_registry_uri(uri)
    experiment = mlflow.get_experiment_by_name(cfg.experiment)
    if experiment is None:
        mlflow.create_experiment(
            cfg.experiment,
            artifact_location=_artifact_location(uri),
            tags={
                EXPERIMENT_KIND_TAG: MODEL_TRAINING,
                "mlflow.note.content": EXPERIMENT_DESCRIPTION,
                VIEW_TAG: landing_view(),
            },
        )
    else:
        client = mlflow.MlflowClient()
        if EXPERIMENT_KIND_TAG not in experiment.tags:
            # a store made before the tag: add it (a kind the user chose in the UI stays)
            client.set_experiment_tag(experiment.experiment_id, EXPERIMENT_KIND_TAG, MODEL_TRAINING)
        if experiment.tags.get(VIEW_TAG) != landing_view():
            # this code's view (users' own views live in their browsers)
            client.set_experiment_tag(experiment.experiment_id, VIEW_TAG, landing_view())
    mlflow.set_experiment(cfg.experiment)
    return uri


def landing_url(experiment_id: str, base: str = "http://127.0.0.1:5000") -> str:
    """The UI page that opens on the experiment's runs, evaluate runs first.

    MLflow 3.18's UI picks its GenAI or model-training pages by a per-browser
    setting (default GenAI: "Send your first trace"), not by the experiment's
    tag; ``workflowType=machine_learning`` in the address overrides it, and
    ``viewStateShareKey`` shows the metric columns of :func:`landing_view`."""
    from urllib.parse import urlencode

    query = urlencode({"workflowType": "machine_learning", "viewStateShareKey": VIEW_KEY})
    return f"{base.rstrip('/')}/#/experiments/{experiment_id}/runs?{query}"


def _artifact_location(uri: str) -> str | None:
    """Artifacts of a local sqlite store go in ``mlartifacts/`` beside the database."""
    if not uri.startswith("sqlite:///"):
        return None  # a server decides for itself
    db = Path(uri.removeprefix("sqlite:///"))
    return (db.resolve().parent / "mlartifacts").as_uri()


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}}`` -> ``{"a.b": 1}``, for logging nested params."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(flatten(v, f"{key}."))
        else:
            out[key] = v
    return out


@contextlib.contextmanager
def stage_run(
    cfg: MlflowConfig,
    stage: str,
    params: Mapping[str, Any] | None = None,
    run_name: str | None = None,
    nested: bool = False,
    tags: Mapping[str, str] | None = None,
) -> Iterator[Any]:
    """Start a tagged run for ``stage`` with ``params`` (nested dicts are flattened)."""
    import mlflow

    if not nested:
        configure(cfg)
    all_tags = run_tags(stage) | {RUN_KIND_TAG: "child" if nested else "stage"} | dict(tags or {})
    with mlflow.start_run(run_name=run_name or stage, nested=nested, tags=all_tags) as run:
        if params:
            flat = {k: (v if v is not None else "null") for k, v in flatten(params).items()}
            items = list(flat.items())
            # log_params takes at most 100 at a time
            for i in range(0, len(items), 100):
                mlflow.log_params(dict(items[i : i + 100]))
        yield run


def print_landing(base: str = "http://127.0.0.1:5000") -> None:
    """Say which page of ``make ui`` opens on the project's runs (``python -m contactguard.tracking.runs``)."""
    import yaml
    from mlflow import MlflowClient

    # params.yaml's mlflow section only (contactguard.config imports this package)
    cfg = MlflowConfig.model_validate(yaml.safe_load(Path("params.yaml").read_text())["mlflow"])
    experiment = MlflowClient(tracking_uri=cfg.resolved_tracking_uri()).get_experiment_by_name(cfg.experiment)
    if experiment is None:
        print(f"MLflow UI on {base} (no '{cfg.experiment}' runs yet: run 'make run' first)")
    else:
        print(f"MLflow UI: open {landing_url(experiment.experiment_id, base)}")


if __name__ == "__main__":
    print_landing()
