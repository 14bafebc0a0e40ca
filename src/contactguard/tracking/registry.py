"""The MLflow model registry: one registered model, one version per trained
model, aliases ``champion`` and ``candidate``, and a promotion history.

Layout (docs/architecture.md): each version is the ONNX model logged with
``mlflow.onnx.log_model(name=..., signature=..., input_example=...,
metadata=<metadata.json>)``, tagged ``library, cv_score, data_hash,
git_commit, onnx_sha256`` and the unseen metrics (``unseen.*``).

History is kept twice, so that neither a tag overwrite nor a hand edit in
the MLflow UI loses it:

* on the version that becomes champion: ``previous_champion`` (the version
  that held the alias before, or ``none``), ``promoted_at``, ``promoted_by``,
  ``promotion_reason``; on the one it replaces: ``demoted_at``,
  ``succeeded_by``;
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


def model_signature(example: Any, probabilities: Any) -> Any:
    from mlflow.models import infer_signature

    from contactguard.artifact import PROBABILITIES

    return infer_signature(example, {PROBABILITIES: probabilities})


@dataclass(frozen=True)
class Registered:
    version: str
    reused: bool  # True: this exact model was registered before, only its tags were refreshed


def register_trained(
    client: MlflowClient,
    name: str,
    model: ModelArtifact,
    input_example: Any,
    tags: Mapping[str, Any],
) -> Registered:
    """Log ``model`` as an MLflow ONNX model in the active run and register it as
    a version of ``name`` with ``tags``; an identical model (same ONNX sha256 and
    data hash) already registered is reused, its tags refreshed."""
    import mlflow
    import numpy as np
    import onnx

    from contactguard.io import sha256_bytes

    sha = model.metadata.get("onnx_sha256") or sha256_bytes(model.onnx_bytes)
    data_hash = str(model.metadata.get("data_hash", ""))
    all_tags = {"library": model.library, "onnx_sha256": sha, "data_hash": data_hash} | dict(tags)
    ensure_registered_model(client, name, description="Collision detector for a continuum manipulator from FBG strain (ONNX).")
    existing = find_version(client, name, sha, data_hash)
    if existing is not None:
        set_version_tags(client, name, existing.version, all_tags)
        return Registered(str(existing.version), reused=True)
    example = np.asarray(input_example, dtype=np.float32)
    info = mlflow.onnx.log_model(
        onnx.load_from_string(model.onnx_bytes),
        name=f"collision-{model.library}",
        signature=model_signature(example, model.predict.matrix(example)),
        input_example=example,
        metadata=dict(model.metadata),
        pip_requirements=mlflow.onnx.get_default_pip_requirements(),
        onnx_execution_providers=["CPUExecutionProvider"],
        save_as_external_data=False,
    )
    # the fluent call links the version to its logged model (MLflow 3); it uses the
    # active registry, which the stage set to the client's with tracking.runs.configure
    mv = mlflow.register_model(info.model_uri, name, tags={k: _tag_value(v) for k, v in all_tags.items()})
    return Registered(str(mv.version), reused=False)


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
) -> Promotion:
    """Point ``alias`` at ``version`` and record it (see the module docstring)."""
    if not ALIAS_RE.match(alias) or alias.lower() == "latest" or re.match(r"^v\d+$", alias):
        raise RegistryError(f"alias {alias!r} is not usable (letters, digits, '_' and '-'; not 'latest' or v<N>)")
    mv = get_version(client, name, version)
    version = str(mv.version)
    previous = alias_version(client, name, alias)
    if previous == version:
        return Promotion(alias, version, previous, changed=False)
    client.set_registered_model_alias(name, alias, version)
    if alias != CHAMPION:
        return Promotion(alias, version, previous, changed=True)
    now = _now()
    set_version_tags(
        client,
        name,
        version,
        {
            "previous_champion": previous or "none",
            "promoted_at": now,
            "promoted_by": by,
            "promotion_reason": reason,
        },
    )
    if previous is not None:
        from mlflow.exceptions import MlflowException

        try:
            set_version_tags(client, name, previous, {"demoted_at": now, "succeeded_by": version})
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
        }
    )
    client.set_registered_model_tag(name, HISTORY_TAG, json.dumps(entries[-HISTORY_KEEP:]))
    return Promotion(alias, version, previous, changed=True)


def clear_alias(client: MlflowClient, name: str, alias: str) -> str | None:
    """Remove ``alias``; return the version it pointed at (None if it was unset)."""
    held = alias_version(client, name, alias)
    if held is not None:
        client.delete_registered_model_alias(name, alias)
    return held
