"""Loading the model the runner uses: from the MLflow registry or a model folder.

Accepted forms of ``uri``:

``models:/<name>@<alias>``
    the registered version the alias points to (``champion``)
``models:/<name>/<version>``
    one registered version
a folder (``models/<library>/``)
    ``metadata.json`` and ``model.onnx`` as docs/architecture.md lays out

Only ONNX is loaded (no pickle), and only after its sha256 matched the one the
registry (version tag ``onnx_sha256``) or the folder (``metadata.json``)
recorded for it.
"""

from __future__ import annotations

import hashlib
import json
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from contactguard.decision import Thresholds
from contactguard.errors import ModelError, RegistryError

_ALIAS = re.compile(r"^models:/(?P<name>[^/@]+)@(?P<alias>[^/@]+)$")
_VERSION = re.compile(r"^models:/(?P<name>[^/@]+)/(?P<version>\d+)$")
REQUIRED_METADATA = ("channel_names", "feature_columns", "features")


@dataclass
class OnlineModel:
    """What the runner needs of a model: the ONNX bytes and how to feed them."""

    uri: str
    onnx_bytes: bytes
    channel_names: list[str]
    feature_columns: list[str]
    features: Any  # the feature spec, for dataset.features.make_transform
    thresholds: Thresholds | None
    library: str = "unknown"
    version: str | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def describe(self) -> str:
        v = f" version {self.version}" if self.version else ""
        return f"{self.uri}{v} ({self.library}, {len(self.channel_names)} channels, {len(self.feature_columns)} features)"


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def load_model(uri: str, tracking_uri: str | None = None) -> OnlineModel:
    """Load and verify the model at ``uri`` (see the module docstring)."""
    if uri.startswith("models:/"):
        return check_features(_from_registry(uri, tracking_uri))
    folder = Path(uri)
    if folder.is_dir():
        return check_features(_from_folder(folder))
    raise ModelError(
        f"model {uri!r}: neither a registry URI (models:/<name>@<alias> or models:/<name>/<version>) "
        "nor an existing model folder; run the train stage or fix runner.model_uri"
    )


STREAM_LAYOUT_FIX = "use a model trained on this sensor layout or fix runner.stream.channel_names"
RECORDING_LAYOUT_FIX = (
    "replay it with a model trained on its layout ('contactguard models' lists them), or replay a recording "
    "of the model's layout (a recording that does not name its channels takes source.channel_names)"
)


def check_layout(model: OnlineModel, stream_channels: list[str], where: str = "the stream", fix: str = STREAM_LAYOUT_FIX) -> None:
    """Refuse a model trained on another sensor layout (channel names and order);
    ``fix`` ends the message (:data:`RECORDING_LAYOUT_FIX` for a replay)."""
    if list(stream_channels) == list(model.channel_names):
        return
    m, s = list(model.channel_names), list(stream_channels)
    if sorted(m) == sorted(s):
        why = "the same channels in another order"
    elif len(m) != len(s):
        why = f"{len(m)} channels against {len(s)}"
    else:
        why = f"channels differ (model has {sorted(set(m) - set(s))}, stream has {sorted(set(s) - set(m))})"
    raise ModelError(
        f"model {model.uri} expects channels {','.join(m)} but {where} has {','.join(s)} ({why}); {fix}"
    )


def check_features(model: OnlineModel) -> OnlineModel:
    """Refuse, at load and naming the model, a feature spec its own channels
    cannot feed (the transform would otherwise fail with a training key's name)."""
    from contactguard.dataset.features import as_spec, make_transform
    from contactguard.errors import DatasetError

    name = model.uri + (f" version {model.version}" if model.version else "")
    try:
        spec = as_spec(model.features)
        ref = spec.reference_wavelength_nm
        if ref is not None and len(ref) != len(model.channel_names):
            raise ModelError(
                f"model {name}: its metadata gives {len(ref)} reference wavelengths for its {len(model.channel_names)} "
                f"channels ({','.join(model.channel_names)}), so its features cannot be computed; re-train it "
                "(dvc repro) or use another model ('contactguard models' lists them)"
            )
        make_transform(spec, model.channel_names)
    except DatasetError as err:
        raise ModelError(f"model {name}: its feature spec cannot be applied to its channels ({err}); re-train it (dvc repro) or use another model") from None
    return model


def _metadata_fields(uri: str, meta: dict[str, Any]) -> dict[str, Any]:
    missing = [k for k in REQUIRED_METADATA if k not in meta]
    if missing:
        raise ModelError(f"model {uri}: metadata lacks {', '.join(missing)}; re-run the train stage that wrote it")
    thresholds = None
    if meta.get("thresholds"):
        try:
            thresholds = Thresholds.from_dict(meta["thresholds"])
        except (KeyError, TypeError, ValueError) as err:
            raise ModelError(f"model {uri}: thresholds {meta['thresholds']!r} unreadable ({err}); re-run train") from None
    return {
        "channel_names": [str(c) for c in meta["channel_names"]],
        "feature_columns": [str(c) for c in meta["feature_columns"]],
        "features": meta["features"],
        "thresholds": thresholds,
        "library": str(meta.get("library", "unknown")),
        "metadata": meta,
    }


def _from_folder(folder: Path) -> OnlineModel:
    meta_path = folder / "metadata.json"
    if not meta_path.exists():
        raise ModelError(f"{meta_path}: not found; a model folder holds metadata.json and model.onnx (run the train stage)")
    try:
        meta = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ModelError(f"{meta_path}: not valid JSON ({err.__class__.__name__}); re-run the train stage") from None
    onnx_path = folder / str(meta.get("onnx_file", "model.onnx"))
    if not onnx_path.exists():
        raise ModelError(f"{onnx_path}: not found; re-run the train stage for {folder}")
    recorded = meta.get("onnx_sha256")
    if not recorded:
        raise ModelError(f"{meta_path}: no onnx_sha256; re-run the train stage so the ONNX file can be verified")
    data = onnx_path.read_bytes()
    _verify(data, str(recorded), str(onnx_path), f"{meta_path} onnx_sha256")
    return OnlineModel(uri=str(folder), onnx_bytes=data, **_metadata_fields(str(folder), meta))


def _verify(data: bytes, recorded: str, what: str, where: str) -> None:
    actual = sha256_bytes(data)
    if actual != recorded.lower():
        raise ModelError(
            f"{what}: sha256 {actual[:12]}… does not match {recorded[:12]}… recorded in {where}; "
            "the file was changed or replaced: re-run train (or re-register the model)"
        )


def _from_registry(uri: str, tracking_uri: str | None) -> OnlineModel:
    import mlflow
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    m_alias, m_version = _ALIAS.match(uri), _VERSION.match(uri)
    if not (m_alias or m_version):
        raise RegistryError(f"model URI {uri!r}: expected models:/<name>@<alias> or models:/<name>/<version>")
    client = MlflowClient(tracking_uri=tracking_uri, registry_uri=tracking_uri)
    try:
        if m_alias:
            name = m_alias["name"]
            mv = client.get_model_version_by_alias(name, m_alias["alias"])
        else:
            assert m_version is not None
            name = m_version["name"]
            mv = client.get_model_version(name, m_version["version"])
    except MlflowException as err:
        first = str(err).splitlines()[0] if str(err) else err.__class__.__name__
        try:  # which fix applies: a model never registered, or a missing alias or version of one
            client.get_registered_model(name)
            if m_alias:
                flag = "" if m_alias["alias"] == "champion" else f" --alias {m_alias['alias']}"
                fix = f"point the alias at a version with 'contactguard promote VERSION{flag}' ('contactguard models' lists them)"
            else:
                fix = "'contactguard models' lists its versions; use one of them (or promote one with 'contactguard promote VERSION')"
        except MlflowException:
            fix = "run the pipeline (dvc repro) so the evaluate stage registers it, or set MLFLOW_TRACKING_URI to the registry that holds it"
        raise RegistryError(
            f"model {uri}: not in the registry at {tracking_uri or mlflow.get_registry_uri()} ({first}); {fix}"
        ) from None
    recorded = (mv.tags or {}).get("onnx_sha256")
    if not recorded:
        raise RegistryError(f"model {name} version {mv.version}: no onnx_sha256 tag; re-register it with the tag so it can be verified")
    with tempfile.TemporaryDirectory(prefix="contactguard-model-") as tmp:
        try:
            local = Path(
                mlflow.artifacts.download_artifacts(
                    artifact_uri=f"models:/{name}/{mv.version}", dst_path=tmp, tracking_uri=tracking_uri
                )
            )
        except (MlflowException, OSError) as err:
            raise RegistryError(f"model {name} version {mv.version}: artifacts cannot be downloaded ({err.__class__.__name__}: {str(err).splitlines()[0] if str(err) else ''})") from None
        mlmodel = _read_mlmodel(local / "MLmodel", uri)
        onnx_rel = (mlmodel.get("flavors", {}).get("onnx", {}) or {}).get("data")
        if not onnx_rel:
            raise ModelError(f"model {name} version {mv.version}: not an ONNX model (no onnx flavor in MLmodel); log it with mlflow.onnx.log_model")
        data = (local / onnx_rel).read_bytes()
    _verify(data, str(recorded), f"model {name} version {mv.version} ({onnx_rel})", "its onnx_sha256 tag")
    meta = mlmodel.get("metadata") or {}
    return OnlineModel(uri=uri, onnx_bytes=data, version=str(mv.version), **_metadata_fields(uri, meta))


def _read_mlmodel(path: Path, uri: str) -> dict[str, Any]:
    import yaml

    if not path.exists():
        raise ModelError(f"model {uri}: no MLmodel file in its artifacts; log it with mlflow.onnx.log_model")
    data = yaml.safe_load(path.read_text())
    if not isinstance(data, dict):
        raise ModelError(f"model {uri}: MLmodel is not a mapping")
    meta = data.get("metadata")
    # Metadata values logged as JSON text come back as strings.
    if isinstance(meta, dict):
        for k, v in list(meta.items()):
            if isinstance(v, str) and v[:1] in "[{":
                try:
                    meta[k] = json.loads(v)
                except json.JSONDecodeError:
                    pass
    return data
