"""The MLflow model registry: one registered model, one version per trained
model, aliases ``champion`` and ``candidate``, and a promotion history.

Layout (docs/evaluation.md, "The registry"): each version is the ONNX model
logged with ``mlflow.onnx.log_model(name=..., signature=..., input_example=...,
metadata=<metadata.json>)``, in the train stage's run of its library when that
run is in this store (so the training run lists the version under
"Registered models"), else in the evaluate stage's child run. A version
carries the tags a person filters on (:data:`VERSION_TAGS`) and its headline
figures, each with its 95 % interval (``unseen.<figure>``, ``oof.<figure>``:
``contactguard.evaluation.publish.FIGURE_TAGS``); its full table of figures,
thresholds and data hash is its description (markdown), and every figure is
a metric of the evaluate run named by its ``evaluate_run`` tag.

History is kept twice, so that neither a tag overwrite nor a hand edit in
the MLflow UI loses it:

* in the description of the version that becomes champion and of the one it
  replaces, one line per change under "History" (when, by whom, from which
  run and experiment, why, which version held the alias before), and the
  ``role`` tag (``champion``, ``former-champion``, ...);
* on the registered model: ``champion_history``, a JSON list of every
  promotion made through contactguard, oldest first.

An alias moved in the MLflow UI is still honoured: the next promotion reads
the previous champion from the alias itself, and :func:`history` flags a
champion that no recorded promotion explains.
"""

from __future__ import annotations

import datetime as dt
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from contactguard.errors import RegistryError

if TYPE_CHECKING:  # mlflow takes seconds to import; only the functions that need it do
    from mlflow import MlflowClient
    from mlflow.entities.model_registry import ModelVersion

    from contactguard.artifact import ModelArtifact

CHAMPION = "champion"
CANDIDATE = "candidate"
HISTORY_TAG = "champion_history"
HISTORY_KEEP = 500  # entries; a registry tag holds 100,000 characters
ALIAS_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_-]*$")
HISTORY_HEADING = "**History**"
# the tags of a version: what a person filters on in the MLflow UI
# (``tags.experiment = 'paper'``, ``tags.gates_passed = 'true'``), and the two the
# loader and the de-duplication need (``onnx_sha256``, ``data_hash``)
VERSION_TAGS = (
    "library",  # sklearn_gbm, sklearn_hist, xgboost, lightgbm
    "experiment",  # the DVC experiment that trained it (DVC_EXP_NAME), "workspace" for a plain dvc repro
    "git_commit",  # the commit it was trained at
    "gates_passed",  # true / false, on the unseen sessions
    "role",  # champion, candidate, former-champion, winner (of an experiment), evaluated
    "layout",  # channels and features it takes, e.g. "9 channels, 21 features"
    "evaluate_run",  # the run whose metrics hold its figures
    "onnx_sha256",  # checked by contactguard.artifact.load
    "data_hash",  # of the offline data it was trained on
)
ROLE = "role"
ALIAS_ROLES = (CHAMPION, CANDIDATE, "former-champion")  # roles an alias gave, kept when a version is re-evaluated
REGISTERED_MODEL_DESCRIPTION = (
    "Collision detector for a continuum manipulator, from its FBG strain channels (ONNX, "
    "one float32 input [N, F], output `probabilities` [N, 2]).\n\n"
    "Every trained model is a version, trained by the run named under *Source run*. "
    "Aliases: **champion**, the version the runner loads (`models:/<name>@champion`), set by the "
    "evaluate stage when the winner passes the gates on the unseen sessions, or by hand with "
    "`contactguard promote VERSION`; **candidate**, the winner of a workspace evaluation that failed a "
    "gate. A DVC experiment (`dvc exp run`) registers its versions, tagged `experiment`, and moves no "
    "alias unless run with `-S evaluate.promote=always`. Version tags: library, experiment, git_commit, "
    "gates_passed, role, layout; figures with their 95 % intervals are in each version's description. "
    "The promotion history is the tag `champion_history` (and `contactguard models --history`)."
)


def connect(tracking_uri: str) -> MlflowClient:
    """A client on ``tracking_uri`` for both tracking and registry."""
    from mlflow import MlflowClient

    return MlflowClient(tracking_uri=tracking_uri, registry_uri=tracking_uri)


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def _is_missing(err: Exception) -> bool:
    return getattr(err, "error_code", "") == "RESOURCE_DOES_NOT_EXIST"


def _where(client: MlflowClient) -> str:
    # only for messages; MlflowClient keeps the registry URI it resolved
    return str(getattr(client, "_registry_uri", "") or "the configured registry")


def ensure_registered_model(client: MlflowClient, name: str, description: str | None = None) -> None:
    from mlflow.exceptions import MlflowException

    try:
        client.get_registered_model(name)
    except MlflowException as err:
        if not _is_missing(err):
            raise RegistryError(f"registry at {_where(client)}: {err.message.splitlines()[0]}") from None
        client.create_registered_model(name, description=description)
        return
    if description is not None and (client.get_registered_model(name).description or "") != description:
        client.update_registered_model(name, description=description)


def get_registered_model(client: MlflowClient, name: str) -> Any:
    from mlflow.exceptions import MlflowException

    try:
        return client.get_registered_model(name)
    except MlflowException as err:
        if _is_missing(err):
            raise RegistryError(
                f"registered model {name!r} not found at {_where(client)}; run the pipeline ('dvc repro') "
                "so the evaluate stage registers the trained models"
            ) from None
        raise RegistryError(f"registry at {_where(client)}: {err.message.splitlines()[0]}") from None


def get_version(client: MlflowClient, name: str, version: str | int) -> ModelVersion:
    from mlflow.exceptions import MlflowException

    get_registered_model(client, name)
    try:
        return client.get_model_version(name, str(version))
    except MlflowException as err:
        if _is_missing(err) or getattr(err, "error_code", "") == "INVALID_PARAMETER_VALUE":
            raise RegistryError(
                f"version {version} of {name!r} not found; 'contactguard models' lists the versions"
            ) from None
        raise RegistryError(f"registry at {_where(client)}: {err.message.splitlines()[0]}") from None


def aliases(client: MlflowClient, name: str) -> dict[str, str]:
    """alias -> version of the registered model."""
    return {k: str(v) for k, v in (get_registered_model(client, name).aliases or {}).items()}


def alias_version(client: MlflowClient, name: str, alias: str) -> str | None:
    return aliases(client, name).get(alias)


def list_versions(client: MlflowClient, name: str) -> list[ModelVersion]:
    """Every version of ``name``, newest first."""
    get_registered_model(client, name)
    found = list(client.search_model_versions(f"name = '{name}'"))
    return sorted(found, key=lambda v: int(v.version), reverse=True)


def find_version(client: MlflowClient, name: str, onnx_sha256: str, data_hash: str | None) -> ModelVersion | None:
    """The version already holding this exact model (same ONNX bytes and training data)."""
    query = f"name = '{name}' and tags.onnx_sha256 = '{onnx_sha256}'"
    hits = [v for v in client.search_model_versions(query) if (v.tags or {}).get("data_hash") == (data_hash or "")]
    return max(hits, key=lambda v: int(v.version)) if hits else None


def _tag_value(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (dict, list)):
        return json.dumps(v, sort_keys=True)
    return str(v)


def set_version_tags(client: MlflowClient, name: str, version: str, tags: Mapping[str, Any]) -> None:
    for key, value in tags.items():
        client.set_model_version_tag(name, str(version), key, _tag_value(value))


@dataclass(frozen=True)
class Registered:
    version: str
    reused: bool  # True: this exact model was registered before, only its tags were refreshed
    run_id: str | None = None  # the run the version links to (the train run where it was logged there)


def layout(model: ModelArtifact) -> str:
    """The ``layout`` tag: what the model takes, e.g. ``9 channels, 21 features``."""
    return f"{len(model.channel_names)} channels, {len(model.feature_columns)} features"


def find_logged_onnx(client: MlflowClient, experiment_ids: list[str], onnx_sha256: str, data_hash: str) -> Any:
    """The newest ONNX model logged by a run (the train stage's) with these bytes and data, or None."""
    from mlflow.exceptions import MlflowException

    if not experiment_ids:
        return None
    try:
        found = client.search_logged_models(
            experiment_ids, filter_string=f"tags.onnx_sha256 = '{onnx_sha256}'", max_results=50
        )
    except MlflowException:  # a server without logged-model search: register from the evaluate run
        return None
    hits = [m for m in found if (m.tags or {}).get("data_hash", "") == data_hash and m.source_run_id]
    return max(hits, key=lambda m: m.creation_timestamp) if hits else None


def _split_history(description: str | None) -> tuple[str, str]:
    text = description or ""
    at = text.find(HISTORY_HEADING)
    return (text, "") if at < 0 else (text[:at].rstrip(), text[at:])


def _with_history_line(description: str | None, line: str) -> str:
    body, hist = _split_history(description)
    hist = hist or HISTORY_HEADING
    return f"{body}\n\n{hist}\n- {line}" if body else f"{hist}\n- {line}"


def describe_version(client: MlflowClient, name: str, version: str, body: str) -> None:
    """Set the version's description to ``body``, keeping its "History" lines."""
    _, hist = _split_history(client.get_model_version(name, version).description)
    client.update_model_version(name, version, description=f"{body}\n\n{hist}" if hist else body)


def add_history_line(client: MlflowClient, name: str, version: str, line: str) -> None:
    current = client.get_model_version(name, version).description
    client.update_model_version(name, version, description=_with_history_line(current, line))


def register_trained(
    client: MlflowClient,
    name: str,
    model: ModelArtifact,
    input_example: Any,
    tags: Mapping[str, Any],
    description: str = "",
    experiment_ids: list[str] | None = None,
) -> Registered:
    """Register ``model`` as a version of ``name`` (``MlflowClient.create_model_version``
    with the logged model's ``models:/<model_id>`` as source, so MLflow 3 links the
    version, its logged model and its run) with ``tags`` (library,
    onnx_sha256, data_hash and layout are added) and ``description``.

    * An identical model (same ONNX sha256 and data hash) already registered is
      reused: its tags and description refreshed, ``experiment`` and
      ``git_commit`` left saying where it was first trained, a ``role`` the
      aliases gave it (champion, candidate, former-champion) kept.
    * Else, where a run of ``experiment_ids`` logged this model (the train
      stage does, :func:`contactguard.artifact.log_onnx_model`), the version is created from that logged
      model with that run as its source run.
    * Else the model is logged in the active run and registered from there.
    """
    import mlflow

    from contactguard.io import sha256_bytes

    sha = model.metadata.get("onnx_sha256") or sha256_bytes(model.onnx_bytes)
    data_hash = str(model.metadata.get("data_hash", ""))
    all_tags = {"library": model.library, "onnx_sha256": sha, "data_hash": data_hash, "layout": layout(model)} | dict(tags)
    ensure_registered_model(client, name, description=REGISTERED_MODEL_DESCRIPTION)
    existing = find_version(client, name, sha, data_hash)
    if existing is not None:
        # where it was first trained, and a role the aliases gave it, stay
        old = dict(existing.tags or {})
        stays = {"experiment", "git_commit"} | ({ROLE} if old.get(ROLE) in ALIAS_ROLES else set())
        kept = {k: v for k, v in all_tags.items() if not (k in stays and k in old)}
        set_version_tags(client, name, existing.version, kept)
        if description:
            describe_version(client, name, str(existing.version), description)
        return Registered(str(existing.version), reused=True, run_id=existing.run_id)
    str_tags = {k: _tag_value(v) for k, v in all_tags.items()}
    logged = find_logged_onnx(client, experiment_ids or [], sha, data_hash)
    if logged is not None:
        mv = client.create_model_version(
            name, source=f"models:/{logged.model_id}", run_id=logged.source_run_id, tags=str_tags,
            description=description or None, model_id=logged.model_id,
        )
        _registered_line(client, name, str(mv.version), logged.source_run_id, "its training run", str_tags)
        return Registered(str(mv.version), reused=False, run_id=logged.source_run_id)
    from contactguard.artifact import log_onnx_model

    info = log_onnx_model(model, input_example)
    run = mlflow.active_run()
    mv = client.create_model_version(
        name, source=info.model_uri, run_id=run.info.run_id if run else None, tags=str_tags,
        description=description or None, model_id=info.model_id,
    )
    _registered_line(client, name, str(mv.version), mv.run_id, "the evaluate run; no training run of it in this store", str_tags)
    return Registered(str(mv.version), reused=False, run_id=mv.run_id)


def _registered_line(client: MlflowClient, name: str, version: str, run_id: str | None, what: str, tags: Mapping[str, str]) -> None:
    origin = ", ".join(
        x for x in (
            f"experiment {tags['experiment']}" if tags.get("experiment") else "",
            f"commit {tags['git_commit'][:12]}" if tags.get("git_commit") else "",
        ) if x
    )
    add_history_line(
        client, name, version, f"{_now()}: registered from run {run_id} ({what})" + (f"; {origin}" if origin else "")
    )


def history(client: MlflowClient, name: str) -> list[dict[str, Any]]:
    """Every promotion to champion made through contactguard, oldest first."""
    raw = (get_registered_model(client, name).tags or {}).get(HISTORY_TAG)
    if not raw:
        return []
    try:
        entries = json.loads(raw)
    except json.JSONDecodeError:
        raise RegistryError(
            f"registered model {name!r}: tag {HISTORY_TAG!r} is not valid JSON; fix or delete it in the MLflow UI"
        ) from None
    return list(entries)


@dataclass(frozen=True)
class Promotion:
    alias: str
    version: str
    previous: str | None  # the version that held the alias before, None if none did
    changed: bool  # False: the version already held the alias, nothing was written


def promote(
    client: MlflowClient,
    name: str,
    version: str | int,
    alias: str = CHAMPION,
    *,
    reason: str,
    by: str,
    run_id: str | None = None,
    experiment: str | None = None,
) -> Promotion:
    """Point ``alias`` at ``version`` and record it (see the module docstring):
    ``by`` who (the evaluate stage, or ``manual (<user>)``), ``run_id`` and
    ``experiment`` the run and DVC experiment that did it, where one did."""
    if not ALIAS_RE.match(alias) or alias.lower() == "latest" or re.match(r"^v\d+$", alias):
        raise RegistryError(f"alias {alias!r} is not usable (letters, digits, '_' and '-'; not 'latest' or v<N>)")
    mv = get_version(client, name, version)
    version = str(mv.version)
    previous = alias_version(client, name, alias)
    if previous == version:
        return Promotion(alias, version, previous, changed=False)
    client.set_registered_model_alias(name, alias, version)
    if alias in (CHAMPION, CANDIDATE):
        client.set_model_version_tag(name, version, ROLE, alias)
    if alias != CHAMPION:
        return Promotion(alias, version, previous, changed=True)
    now = _now()
    where = "".join(
        [f" in run {run_id}" if run_id else "", f" of experiment {experiment}" if experiment else ""]
    )
    was = f"version {previous}" if previous else "none"
    add_history_line(client, name, version, f"{now}: champion (was {was}), by {by}{where}: {reason}")
    if previous is not None:
        from mlflow.exceptions import MlflowException

        try:
            client.set_model_version_tag(name, previous, ROLE, "former-champion")
            add_history_line(client, name, previous, f"{now}: no longer champion, succeeded by version {version} (by {by}{where})")
        except MlflowException:  # the old version may have been deleted in the UI; the history still names it
            pass
    entries = history(client, name)
    entries.append(
        {
            "version": version,
            "library": (mv.tags or {}).get("library", ""),
            "previous": previous,
            "at": now,
            "by": by,
            "reason": reason,
            "run_id": run_id,
            "experiment": experiment,
        }
    )
    client.set_registered_model_tag(name, HISTORY_TAG, json.dumps(entries[-HISTORY_KEEP:]))
    return Promotion(alias, version, previous, changed=True)


def clear_alias(client: MlflowClient, name: str, alias: str) -> str | None:
    """Remove ``alias``; return the version it pointed at (None if it was unset)."""
    held = alias_version(client, name, alias)
    if held is not None:
        client.delete_registered_model_alias(name, alias)
        if (client.get_model_version(name, held).tags or {}).get(ROLE) == alias:
            client.set_model_version_tag(name, held, ROLE, "evaluated")
    return held


# the evaluate run's metrics a listing shows, and the tags versions registered
# before the tags were cut carried them in
FIGURES = {
    "cv_score": ("cv_score", "cv_score"),
    "balanced_accuracy": ("overall.balanced_accuracy", "unseen.balanced_accuracy"),
    "latency_p95_ms": ("overall.latency_p95_ms", "unseen.latency_p95_ms"),
    "false_alarms_per_min": ("overall.false_alarms_per_min", "unseen.false_alarms_per_min"),
    "missed_share": ("overall.missed_share", "unseen.missed_share"),
}


def version_figures(client: MlflowClient, mv: ModelVersion) -> dict[str, float]:
    """A version's headline figures: the metrics of the evaluate run its
    ``evaluate_run`` tag names (older versions: their ``unseen.*`` tags)."""
    from mlflow.exceptions import MlflowException

    tags = dict(mv.tags or {})
    metrics: dict[str, float] = {}
    if tags.get("evaluate_run"):
        try:
            metrics = dict(client.get_run(tags["evaluate_run"]).data.metrics)
        except MlflowException:  # the run was deleted: the description still holds the figures
            metrics = {}
    out: dict[str, float] = {}
    for key, (metric, tag) in FIGURES.items():
        # the evaluate run logs unseen.<figure> (earlier runs: overall.<figure>)
        found = next((m for m in (tag, metric) if m in metrics), None)
        if found is not None:
            out[key] = float(metrics[found])
            continue
        try:  # a headline tag read "value [lo, hi]"
            out[key] = float(str(tags[tag]).split()[0])
        except (KeyError, ValueError, IndexError):
            pass
    return out


def gate_failures(client: MlflowClient, mv: ModelVersion) -> str:
    """Why a version failed the gates, from its evaluate run (older versions: their tag)."""
    from mlflow.exceptions import MlflowException

    tags = dict(mv.tags or {})
    if tags.get("gate_failures"):
        return tags["gate_failures"]
    if tags.get("evaluate_run"):
        try:
            return client.get_run(tags["evaluate_run"]).data.tags.get("gate_failures", "see its description")
        except MlflowException:
            pass
    return "see its description"


def version_layout(name: str, mv: ModelVersion, tracking_uri: str | None = None) -> str | None:
    """The version's ``layout`` tag, or (a version registered before the tag) the
    same read from its MLmodel metadata; None when neither says."""
    tag = (mv.tags or {}).get("layout")
    if tag:
        return tag
    import os
    import tempfile
    from pathlib import Path

    import mlflow
    import yaml
    from mlflow.exceptions import MlflowException

    os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")
    try:
        with tempfile.TemporaryDirectory(prefix="contactguard-mlmodel-") as tmp:
            path = mlflow.artifacts.download_artifacts(
                artifact_uri=f"models:/{name}/{mv.version}/MLmodel", dst_path=tmp, tracking_uri=tracking_uri
            )
            meta = (yaml.safe_load(Path(path).read_text()) or {}).get("metadata") or {}
    except (MlflowException, OSError, yaml.YAMLError):
        return None
    counts = []
    for key in ("channel_names", "feature_columns"):
        value = meta.get(key)
        if isinstance(value, str):  # logged as JSON text
            try:
                value = json.loads(value)
            except json.JSONDecodeError:
                return None
        if not isinstance(value, list):
            return None
        counts.append(len(value))
    return f"{counts[0]} channels, {counts[1]} features"
