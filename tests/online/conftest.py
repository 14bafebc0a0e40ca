"""Tiny real models for the runner's tests: a small sklearn GradientBoosting
classifier trained on synthetic sessions, exported with skl2onnx, laid out as
a models/<library>/ folder and logged to a temporary sqlite registry."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from contactguard.artifact import ModelMetadata, write_model
from contactguard.dataset.features import feature_names, make_transform
from contactguard.recordings.session import Session
from support.recordings import synthetic_session

SPEC = {"raw": True, "differential": True, "bending": False, "fibre_angles_deg": []}
THRESHOLDS = {"on": 0.6, "off": 0.4, "min_hold_s": 0.05}


@dataclass
class TinyModel:
    clf: Any
    folder: Path
    onnx_bytes: bytes
    channel_names: list[str]
    spec: dict[str, Any]

    def batch_probabilities(self, wavelengths: np.ndarray) -> np.ndarray:
        x = make_transform(self.spec, self.channel_names)(wavelengths)
        return self.clf.predict_proba(x)[:, 1]


def session(seed: int = 0, duration_s: float = 6.0, session_id: str = "s0", nan_rows: tuple[int, ...] = ()) -> Session:
    s = synthetic_session(session_id, duration_s=duration_s, camera_rate_hz=None, seed=seed, ground_truth=True, role="unseen")
    if nan_rows:
        s.fbg.loc[list(nan_rows), s.meta.channel_names[1]] = np.nan
    return s


def export_onnx(clf: Any, n_features: int) -> bytes:
    from skl2onnx import to_onnx

    onx = to_onnx(clf, np.zeros((1, n_features), dtype=np.float32), options={id(clf): {"zipmap": False}}, target_opset={"": 17, "ai.onnx.ml": 3})
    outputs = [o.name for o in onx.graph.output]
    assert "probabilities" in outputs, outputs
    return onx.SerializeToString()


def write_model_folder(folder: Path, clf: Any, onnx_bytes: bytes, channels: list[str], spec: dict[str, Any], **overrides: Any) -> Path:
    meta = ModelMetadata(
        library="sklearn_gbm",
        feature_columns=feature_names(spec, channels),
        channel_names=channels,
        features=spec,
        params={"n_estimators": clf.n_estimators, "max_depth": clf.max_depth},
        data_hash="test",
        fit_time_s=0.1,
        thresholds=THRESHOLDS,
    )
    write_model(folder, onnx_bytes, dataclasses.replace(meta, **overrides))
    return folder


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory: pytest.TempPathFactory) -> TinyModel:
    from sklearn.ensemble import GradientBoostingClassifier

    sessions = [session(seed=k, duration_s=10.0) for k in range(3)]
    channels = sessions[0].meta.channel_names
    transform = make_transform(SPEC, channels)
    x = np.concatenate([transform(s.fbg[channels].to_numpy()) for s in sessions])
    y = np.concatenate([s.ground_truth["contact"].to_numpy() for s in sessions])
    clf = GradientBoostingClassifier(n_estimators=60, max_depth=3, learning_rate=0.3, random_state=0).fit(x, y)
    onnx_bytes = export_onnx(clf, x.shape[1])
    folder = write_model_folder(tmp_path_factory.mktemp("models") / "sklearn_gbm", clf, onnx_bytes, channels, SPEC)
    return TinyModel(clf, folder, onnx_bytes, channels, SPEC)


@dataclass
class LocatedModel:
    """The tiny classifier with location and force regressors in its model.onnx,
    as the train stage ships them (learners.regressor.merge_outputs)."""

    tiny: TinyModel
    folder: Path
    onnx_bytes: bytes

    def batch_values(self, wavelengths: np.ndarray, output: str) -> np.ndarray:
        from contactguard.learners.regressor import onnx_values

        x = make_transform(self.tiny.spec, self.tiny.channel_names)(wavelengths)
        return onnx_values(self.onnx_bytes, x, output)


@pytest.fixture(scope="session")
def located_model(tiny_model: TinyModel, tmp_path_factory: pytest.TempPathFactory) -> LocatedModel:
    import onnx

    from contactguard.learners.base import Knobs
    from contactguard.learners.regressor import Regressor, merge_outputs

    sessions = [session(seed=k, duration_s=10.0) for k in range(3)]
    transform = make_transform(SPEC, tiny_model.channel_names)
    x = np.concatenate([transform(s.fbg[tiny_model.channel_names].to_numpy()) for s in sessions]).astype(np.float32)
    # targets that vary with the features, so every tree has something to split
    z = (x[:, 0] - x[:, 0].mean()) / x[:, 0].std()
    knobs = Knobs(n_estimators=40, max_depth=3, learning_rate=0.3)
    loc = Regressor("sklearn_gbm", knobs).fit(x, 20.0 + 8.0 * np.tanh(z)).to_onnx("location")
    # the force as the pipeline fits it by default: its square root (model.regression.force_transform)
    force = Regressor("sklearn_gbm", knobs, transform="sqrt").fit(x, 0.5 + 0.4 * np.tanh(z)).to_onnx("force")
    merged = merge_outputs(onnx.load_from_string(tiny_model.onnx_bytes), {"location": loc, "force": force}).SerializeToString()
    targets = {"location": {"unit": "mm", "label": "label_s_mm"}, "force": {"unit": "N", "label": "gt_force_n"}}
    folder = write_model_folder(
        tmp_path_factory.mktemp("models") / "sklearn_gbm", tiny_model.clf, merged, tiny_model.channel_names, SPEC, targets=targets
    )
    return LocatedModel(tiny_model, folder, merged)


@pytest.fixture(scope="session")
def registry(tiny_model: TinyModel, tmp_path_factory: pytest.TempPathFactory) -> str:
    """A sqlite registry holding the tiny model as version 1, alias champion."""
    import mlflow
    import onnx
    from mlflow.models import infer_signature
    from mlflow.tracking import MlflowClient

    root = tmp_path_factory.mktemp("mlflow")
    uri = f"sqlite:///{root / 'mlflow.db'}"
    meta = json.loads((tiny_model.folder / "metadata.json").read_text())
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MLFLOW_TRACKING_URI", uri)
        mlflow.set_tracking_uri(uri)
        mlflow.set_registry_uri(uri)
        exp = mlflow.create_experiment("t", artifact_location=(root / "artifacts").as_uri())
        x = np.zeros((1, len(meta["feature_columns"])), dtype=np.float32)
        with mlflow.start_run(experiment_id=exp):
            info = mlflow.onnx.log_model(
                onnx.load_from_string(tiny_model.onnx_bytes), name="model",
                signature=infer_signature(x, np.zeros((1, 2), dtype=np.float32)),
                metadata=meta, registered_model_name="cg-test",
            )
        client = MlflowClient(uri, uri)
        version = info.registered_model_version
        # The tag is the sha256 of what the registry holds.
        local = Path(mlflow.artifacts.download_artifacts(artifact_uri=f"models:/cg-test/{version}", dst_path=str(root / "dl")))
        client.set_model_version_tag("cg-test", str(version), "onnx_sha256", hashlib.sha256((local / "model.onnx").read_bytes()).hexdigest())
        client.set_registered_model_alias("cg-test", "champion", str(version))
    return uri


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port
