"""MLflow runs tagged so that a DVC experiment and its runs can be matched."""

from __future__ import annotations

import contextlib
import os
import subprocess
from pathlib import Path
from collections.abc import Iterator, Mapping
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


def run_tags(stage: str | None = None) -> dict[str, str]:
    """Tags every run carries: git commit, DVC experiment name and stage when present."""
    tags: dict[str, str] = {}
    commit = git_commit()
    if commit:
        tags["git_commit"] = commit
        tags["mlflow.source.git.commit"] = commit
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
    if mlflow.get_experiment_by_name(cfg.experiment) is None:
        mlflow.create_experiment(cfg.experiment, artifact_location=_artifact_location(uri))
    mlflow.set_experiment(cfg.experiment)
    return uri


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
    all_tags = run_tags(stage) | dict(tags or {})
    with mlflow.start_run(run_name=run_name or stage, nested=nested, tags=all_tags) as run:
        if params:
            flat = {k: (v if v is not None else "null") for k, v in flatten(params).items()}
            items = list(flat.items())
            # log_params takes at most 100 at a time
            for i in range(0, len(items), 100):
                mlflow.log_params(dict(items[i : i + 100]))
        yield run
