"""The model artifact: ``models/<library>/`` and its registered versions.

One module owns the folder the train stage writes and everything that reads it
(docs/architecture.md):

* :class:`ModelMetadata`, the typed ``metadata.json``;
* :func:`write_model`, the one writer (train and the test fixtures);
* :func:`load`, the one loader, for a folder or a registry URI
  (``models:/<name>@<alias>``, ``models:/<name>/<version>``), which refuses ONNX
  bytes whose sha256 differs from the one recorded (``metadata.json``'s
  ``onnx_sha256``, the version's ``onnx_sha256`` tag);
* :func:`session`, the one ONNX Runtime session set-up, and
  :data:`PROBABILITIES`, the output every consumer reads.

Only ONNX is loaded here (no pickle); the native model is read back by
:func:`contactguard.training.load_native`.
"""

from __future__ import annotations

import dataclasses
import json
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from contactguard.decision import Thresholds
from contactguard.errors import ModelError, RegistryError
from contactguard.io import atomic_path, read_json, sha256_bytes, write_json_atomically

PROBABILITIES = "probabilities"  # the ONNX output: [N, 2] float32, column 1 = collision
METADATA_FILE = "metadata.json"
ONNX_FILE = "model.onnx"
MODELS_URI = re.compile(r"^models:/(?P<name>[^/@]+)(?:@(?P<alias>[^/@]+)|/(?P<version>\d+))$")
RETRAIN = "re-run the train stage ('dvc repro train')"


@dataclass
class ModelMetadata:
    """``metadata.json``: what a model was trained on and how to feed it.

    The field order is the file's key order. ``features`` is the feature spec
    (``dataset.features.make_transform``); ``thresholds`` the hysteresis
    thresholds chosen out of fold (``decision.Thresholds.to_dict``);
    ``wavelength_range_nm`` the range of raw wavelengths the offline sessions
    held, which the runner's plausibility check widens by a margin.
    """

    library: str
    feature_columns: list[str]
    channel_names: list[str] = field(default_factory=list)
    features: Any = None
    params: dict[str, Any] = field(default_factory=dict)
    native_params: dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    data_hash: str = ""
    n_train: int = 0
    fit_time_s: float | None = None
    native_file: str | None = None
    onnx_file: str = ONNX_FILE
    onnx_sha256: str = ""  # filled in by write_model
    onnx_max_abs_diff: float | None = None
    onnx_parity_atol: float | None = None
    thresholds: dict[str, Any] | None = None
    cv: dict[str, Any] = field(default_factory=dict)
    # the raw wavelengths the training data saw, per channel in channel_names order:
    # {"min": [...], "max": [...]} (nm; align's dataset.json); None for older models
    wavelength_range_nm: dict[str, list[float]] | None = None
    # regressors inside model.onnx, by output name ("location" mm, "force" N):
    # {"label", "unit", "params", "cv", "onnx_max_abs_diff", ...}; {} for none
    targets: dict[str, Any] = field(default_factory=dict)
    # inputs only the regressors read, after feature_columns in model.onnx's
    # input (align.features.actuation_for: regressors); [] for none, and then
    # left out of the file, which reads as before
    regressor_columns: list[str] = field(default_factory=list)

    REQUIRED = ("library", "feature_columns")

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        if not self.regressor_columns:
            del d["regressor_columns"]
        return d

    @classmethod
    def from_dict(cls, data: Any, where: str) -> ModelMetadata:
        """Validate a parsed ``metadata.json`` (or an MLmodel's metadata); ``where`` names it in errors."""
        if not isinstance(data, dict):
            raise ModelError(f"{where}: expected a JSON object; {RETRAIN}")
        missing = [k for k in cls.REQUIRED if k not in data]
        if missing:
            raise ModelError(f"{where}: missing {', '.join(map(repr, missing))}; {RETRAIN}")
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in data.items() if k in known})

    def parsed_thresholds(self, where: str) -> Thresholds | None:
        if not self.thresholds:
            return None
        try:
            return Thresholds.from_dict(self.thresholds)
        except (KeyError, TypeError, ValueError) as err:
            raise ModelError(f"{where}: thresholds {self.thresholds!r} unreadable ({err}); {RETRAIN}") from None


def read_metadata(model_dir: str | Path) -> ModelMetadata:
    """``models/<library>/metadata.json``, validated."""
    path = Path(model_dir) / METADATA_FILE
    raw = read_json(path, ModelError, f"run 'contactguard stage train --library <library>' or {RETRAIN}")
    return ModelMetadata.from_dict(raw, str(path))


def write_model(
    target: str | Path, onnx_bytes: bytes, metadata: ModelMetadata, native: Any = None
) -> ModelMetadata:
    """Write the model folder at ``target`` atomically: ``model.onnx``, the native
    file (``native(folder) -> Path``, e.g. ``Learner.save``; None for none) and
    ``metadata.json`` with ``onnx_sha256`` (and ``native_file``) filled in."""
    with atomic_path(target) as tmp:
        tmp.mkdir(parents=True)
        native_file = native(tmp).name if native is not None else metadata.native_file
        (tmp / metadata.onnx_file).write_bytes(onnx_bytes)
        written = dataclasses.replace(metadata, native_file=native_file, onnx_sha256=sha256_bytes(onnx_bytes))
        write_json_atomically(written.to_dict(), tmp / METADATA_FILE)
    return written


def session(onnx: bytes | Any, n_threads: int = 1, where: str = "ONNX model") -> Any:
    """An ONNX Runtime session on the CPU for a model (bytes or ``onnx.ModelProto``).

    Sequential, ``n_threads`` intra-op threads, no spinning: the cores are shared
    with other jobs, and a spinning thread costs them (docs/online.md).
    """
    import onnxruntime as ort

    data = onnx if isinstance(onnx, bytes | bytearray) else onnx.SerializeToString()
    so = ort.SessionOptions()
    so.intra_op_num_threads = n_threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.log_severity_level = 3  # the converters' shapes are fixed; keep ORT quiet
    try:
        return ort.InferenceSession(bytes(data), so, providers=["CPUExecutionProvider"])
    except Exception as err:  # onnxruntime raises its own untyped errors on a bad model
        first = str(err).splitlines()[0][:200] if str(err) else err.__class__.__name__
        raise ModelError(f"{where}: ONNX Runtime refuses it ({first}); re-export it (re-run the train stage) or use another model") from None


class OnnxProbabilities:
    """Collision probability from an ONNX model: one float32 input [N, F], output
    ``probabilities`` [N, 2]."""

    def __init__(self, onnx_bytes: bytes, where: str, n_threads: int = 1) -> None:
        self.where = where
        self._session = session(onnx_bytes, n_threads, where)
        inputs = self._session.get_inputs()
        if len(inputs) != 1:
            raise ModelError(f"{where}: expected one input, found {len(inputs)}")
        self._input = inputs[0].name
        outputs = [o.name for o in self._session.get_outputs()]
        if PROBABILITIES not in outputs:
            raise ModelError(f"{where}: no output named {PROBABILITIES!r} (found {outputs}); export with zipmap disabled")
        self.n_features = inputs[0].shape[1] if len(inputs[0].shape) == 2 else None

    def matrix(self, x: np.ndarray) -> np.ndarray:
        """The model's ``probabilities`` output as it is: [N, 2] float32."""
        x = np.ascontiguousarray(x, dtype=np.float32)
        (proba,) = self._session.run([PROBABILITIES], {self._input: x})
        proba = np.asarray(proba)
        if proba.ndim != 2 or proba.shape[1] != 2:
            raise ModelError(f"{self.where}: output {PROBABILITIES!r} has shape {proba.shape}, expected [N, 2]")
        return proba

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """P(collision) per row, shape (N,), float64."""
        return self.matrix(x)[:, 1].astype(np.float64)


@dataclass
class ModelArtifact:
    """A loaded, verified model: the ONNX bytes and how to feed them.

    ``metadata`` is the stored mapping as it is (logged to the registry
    unchanged); ``meta`` its typed view. ``directory`` is set for a folder,
    ``version`` and ``tags`` for a registered model.
    """

    uri: str
    onnx_bytes: bytes
    metadata: dict[str, Any]
    meta: ModelMetadata
    directory: Path | None = None
    version: str | None = None
    tags: dict[str, str] = field(default_factory=dict)
    n_threads: int = 1
    # how errors name the ONNX file of a registered version (a folder's is its path)
    location: str | None = None
    _predict: OnnxProbabilities | None = field(default=None, repr=False)

    @property
    def library(self) -> str:
        return str(self.meta.library)

    @property
    def feature_columns(self) -> list[str]:
        """The collision classifier's input columns."""
        return [str(c) for c in self.meta.feature_columns]

    @property
    def regressor_columns(self) -> list[str]:
        """Inputs only the location and force regressors read ([] for none)."""
        return [str(c) for c in self.meta.regressor_columns or []]

    @property
    def input_columns(self) -> list[str]:
        """model.onnx's input: the feature columns, then the regressors' own."""
        return self.feature_columns + self.regressor_columns

    @property
    def channel_names(self) -> list[str]:
        return [str(c) for c in self.meta.channel_names]

    @property
    def features(self) -> Any:
        return self.meta.features

    @property
    def thresholds(self) -> Thresholds | None:
        return self.meta.parsed_thresholds(f"model {self.uri}")

    def required_thresholds(self) -> Thresholds:
        """The thresholds, refusing a model that has none (evaluation needs them)."""
        th = self.thresholds
        if th is None:
            raise ModelError(f"model {self.uri}: metadata has no 'thresholds'; {RETRAIN}")
        return th

    @property
    def onnx_path(self) -> Path | None:
        return self.directory / self.meta.onnx_file if self.directory is not None else None

    @property
    def predict(self) -> OnnxProbabilities:
        """P(collision) for a feature matrix (ONNX Runtime, built on first use)."""
        if self._predict is None:
            self._predict = OnnxProbabilities(self.onnx_bytes, str(self.onnx_path or self.location or self.uri), self.n_threads)
        return self._predict

    def _inputs(self, table: pd.DataFrame) -> np.ndarray:
        missing = [c for c in self.input_columns if c not in table.columns]
        if missing:
            raise ModelError(
                f"{self.uri}: feature columns {missing[:3]} are not in the table; "
                "the model and the dataset disagree, rerun 'dvc repro'"
            )
        return table[self.input_columns].to_numpy(dtype=np.float32)

    def probabilities(self, table: pd.DataFrame) -> np.ndarray:
        """P(collision) per row of a table holding the model's input columns."""
        return self.predict(self._inputs(table))

    @property
    def targets(self) -> list[str]:
        """The regressors' outputs in model.onnx ("location" mm, "force" N), as metadata lists them."""
        return [str(k) for k in (self.meta.targets or {})]

    def values(self, table: pd.DataFrame) -> dict[str, np.ndarray]:
        """Each regressor's output (float64, (N,)) per row of a table holding the
        input columns; NaN where a row lacks one of the regressors' own inputs."""
        if not self.targets:
            return {}
        x = self._inputs(table)
        sess = session(self.onnx_bytes, self.n_threads, str(self.onnx_path or self.location or self.uri))
        out = sess.run(self.targets, {sess.get_inputs()[0].name: np.ascontiguousarray(x)})
        lacking = ~np.isfinite(x[:, len(self.feature_columns) :]).all(axis=1)
        return {name: np.where(lacking, np.nan, np.asarray(v, dtype=np.float64).reshape(len(x), -1)[:, 0]) for name, v in zip(self.targets, out, strict=True)}

    @property
    def name(self) -> str:
        """How messages name the model: its URI, and its registry version if it has one."""
        return self.uri + (f" version {self.version}" if self.version else "")

    def describe(self) -> str:
        return f"{self.name} ({self.library}, {len(self.channel_names)} channels, {len(self.feature_columns)} features)"


def _same(a: Any, b: Any) -> bool:
    """Equal, floats to 1e-9 (a feature spec read back from JSON or YAML)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool) and not isinstance(b, bool):
        return bool(np.isclose(float(a), float(b), rtol=1e-9, atol=0.0))
    return bool(a == b)


def check_dataset(model: ModelArtifact, spec: dict[str, Any], where: str) -> None:
    """Refuse a model whose reference (channel layout, feature columns, feature spec
    in its metadata) differs from the dataset's ``spec`` (``dataset.json``, named
    ``where``): its figures on that dataset would mean nothing."""
    m_ch, d_ch = model.channel_names, [str(c) for c in spec.get("channel_names") or []]
    m_f, d_f = model.feature_columns, [str(c) for c in spec.get("feature_columns") or []]
    why = None
    if "channel_names" in spec and m_ch != d_ch:
        if len(m_ch) != len(d_ch):
            why = f"{len(m_ch)} channels against {len(d_ch)}"
        elif sorted(m_ch) == sorted(d_ch):
            why = "the same channels in another order"
        else:
            why = f"channels differ (model has {sorted(set(m_ch) - set(d_ch))}, dataset has {sorted(set(d_ch) - set(m_ch))})"
    elif m_f != d_f:
        if len(m_f) != len(d_f):
            why = f"{len(m_f)} feature columns against {len(d_f)}"
        else:
            diff = next(i for i, (a, b) in enumerate(zip(m_f, d_f, strict=True)) if a != b)
            why = f"feature column {diff} is {m_f[diff]!r} in the model, {d_f[diff]!r} in the dataset"
    elif model.regressor_columns and model.regressor_columns != [str(c) for c in spec.get("regressor_columns") or []]:
        why = f"the regressors' own inputs differ ({len(model.regressor_columns)} in the model, {len(spec.get('regressor_columns') or [])} in the dataset)"
    elif "features" in spec and not _same(model.features, spec["features"]):
        keys = sorted(
            k for k in set(model.features or {}) | set(spec["features"] or {})
            if not _same((model.features or {}).get(k), (spec["features"] or {}).get(k))
        ) if isinstance(model.features, dict) and isinstance(spec["features"], dict) else []
        why = "the feature spec differs" + (f" ({', '.join(keys[:4])})" if keys else "")
    if why is not None:
        raise ModelError(
            f"model {model.name} ({len(m_ch)} channels, {len(m_f)} features) does not fit dataset {where} "
            f"({len(d_ch)} channels, {len(d_f)} features): {why}; retrain it on this dataset ('dvc repro train') "
            "or evaluate it on the dataset it was trained on"
        )


def log_onnx_model(model: ModelArtifact, input_example: Any) -> Any:
    """Log ``model`` as an MLflow ONNX model in the active run: its metadata as the
    MLmodel metadata (what :func:`load` reads back from the registry), a signature,
    and tags ``onnx_sha256``, ``data_hash``, ``library`` by which the evaluate stage
    finds it to register it (:func:`contactguard.tracking.registry.register_trained`).
    Return MLflow's ``ModelInfo``."""
    import mlflow
    import onnx
    from mlflow.models import infer_signature

    example = np.asarray(input_example, dtype=np.float32)
    sha = model.metadata.get("onnx_sha256") or sha256_bytes(model.onnx_bytes)
    return mlflow.onnx.log_model(
        onnx.load_from_string(model.onnx_bytes),
        name=f"collision-{model.library}",
        signature=infer_signature(example, {PROBABILITIES: model.predict.matrix(example)}),
        input_example=example,
        metadata=dict(model.metadata),
        pip_requirements=mlflow.onnx.get_default_pip_requirements(),
        onnx_execution_providers=["CPUExecutionProvider"],
        save_as_external_data=False,
        tags={"onnx_sha256": sha, "data_hash": str(model.metadata.get("data_hash", "")), "library": model.library},
    )


def load(uri: str | Path, tracking_uri: str | None = None, n_threads: int = 1) -> ModelArtifact:
    """Load and verify the model at ``uri``: a model folder or a registry URI."""
    text = str(uri)
    if text.startswith("models:/"):
        return _from_registry(text, tracking_uri, n_threads)
    folder = Path(text)
    if folder.is_dir():
        return _from_folder(folder, n_threads)
    raise ModelError(
        f"model {text!r}: neither a registry URI (models:/<name>@<alias> or models:/<name>/<version>) "
        "nor an existing model folder; run the train stage or fix runner.model_uri"
    )


def _verify(data: bytes, recorded: str, what: str, where: str, error: type[Exception] = ModelError) -> None:
    actual = sha256_bytes(data)
    if actual != recorded.lower():
        raise error(
            f"{what}: sha256 {actual[:12]}… does not match {recorded[:12]}… recorded in {where}; "
            "the file was changed or replaced: re-run train (or re-register the model)"
        )


def _check_features(artifact: ModelArtifact) -> ModelArtifact:
    n = artifact.predict.n_features
    if isinstance(n, int) and n != len(artifact.input_columns):
        raise ModelError(
            f"{artifact.onnx_path or artifact.uri}: takes {n} features but metadata.json lists {len(artifact.input_columns)}; {RETRAIN}"
        )
    return artifact


def _from_folder(folder: Path, n_threads: int) -> ModelArtifact:
    meta_path = folder / METADATA_FILE
    raw = read_json(meta_path, ModelError, "a model folder holds metadata.json and model.onnx: run the train stage")
    meta = ModelMetadata.from_dict(raw, str(meta_path))
    onnx_path = folder / meta.onnx_file
    if not onnx_path.exists():
        raise ModelError(f"{onnx_path}: not found; re-run the train stage for {folder}")
    if not meta.onnx_sha256:
        raise ModelError(f"{meta_path}: no onnx_sha256; re-run the train stage so the ONNX file can be verified")
    data = onnx_path.read_bytes()
    _verify(data, meta.onnx_sha256, str(onnx_path), f"{meta_path} onnx_sha256")
    return _check_features(ModelArtifact(str(folder), data, raw, meta, directory=folder, n_threads=n_threads))


def _from_registry(uri: str, tracking_uri: str | None, n_threads: int) -> ModelArtifact:
    import mlflow
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    m = MODELS_URI.match(uri)
    if not m:
        raise RegistryError(f"model URI {uri!r}: expected models:/<name>@<alias> or models:/<name>/<version>")
    name = m["name"]
    client = MlflowClient(tracking_uri=tracking_uri, registry_uri=tracking_uri)
    try:
        if m["alias"]:
            mv = client.get_model_version_by_alias(name, m["alias"])
        else:
            mv = client.get_model_version(name, m["version"])
    except MlflowException as err:
        first = str(err).splitlines()[0] if str(err) else err.__class__.__name__
        try:  # which fix applies: a model never registered, or a missing alias or version of one
            client.get_registered_model(name)
            if m["alias"]:
                flag = "" if m["alias"] == "champion" else f" --alias {m['alias']}"
                fix = f"point the alias at a version with 'contactguard promote VERSION{flag}' ('contactguard models' lists them)"
            else:
                fix = "'contactguard models' lists its versions; use one of them (or promote one with 'contactguard promote VERSION')"
        except MlflowException:
            fix = "run the pipeline (dvc repro) so the evaluate stage registers it, or set MLFLOW_TRACKING_URI to the registry that holds it"
        raise RegistryError(
            f"model {uri}: not in the registry at {tracking_uri or mlflow.get_registry_uri()} ({first}); {fix}"
        ) from None
    tags = dict(mv.tags or {})
    recorded = tags.get("onnx_sha256")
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
        version = f"model {name} version {mv.version}"
        fix = "re-register it (dvc repro) or use another version ('contactguard models' lists them)"
        mlmodel = _read_mlmodel(local / "MLmodel", f"{version} ({mv.source})", fix)
        onnx_rel = (mlmodel.get("flavors", {}).get("onnx", {}) or {}).get("data")
        if not onnx_rel:
            raise ModelError(f"{version}: not an ONNX model (no onnx flavor in MLmodel); log it with mlflow.onnx.log_model")
        try:
            data = (local / onnx_rel).read_bytes()
        except OSError as err:  # deleted from the artifact store (the download skips what is not there)
            why = "missing" if isinstance(err, FileNotFoundError) else (err.strerror or err.__class__.__name__)
            raise ModelError(f"{version}: its artifact {onnx_rel} is {why} in the registry's store ({mv.source}/{onnx_rel}); {fix}") from None
    what = f"{version} ({onnx_rel})"
    _verify(data, str(recorded), what, "its onnx_sha256 tag")
    raw = mlmodel.get("metadata") or {}
    meta = ModelMetadata.from_dict(raw, f"model {uri} (MLmodel metadata)")
    if meta.onnx_sha256:
        _verify(data, meta.onnx_sha256, what, "its metadata's onnx_sha256")
    for key in ("channel_names", "features"):
        if key not in raw:
            raise ModelError(f"model {uri}: metadata lacks {key}; re-run the train stage that wrote it")
    return _check_features(ModelArtifact(uri, data, raw, meta, version=str(mv.version), tags=tags, n_threads=n_threads, location=what))


def _read_mlmodel(path: Path, where: str, fix: str) -> dict[str, Any]:
    """The MLmodel file's mapping; ``where`` names the version and its artifact location in errors."""
    import yaml

    if not path.exists():
        raise ModelError(f"{where}: no MLmodel file in its artifacts; log it with mlflow.onnx.log_model")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        at = f" (line {mark.line + 1})" if mark is not None else ""
        raise ModelError(f"{where}: its MLmodel file is not valid YAML{at}; {fix}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ModelError(f"{where}: its MLmodel file cannot be read ({err.__class__.__name__}); {fix}") from None
    if not isinstance(data, dict):
        raise ModelError(f"{where}: MLmodel is not a mapping; {fix}")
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
