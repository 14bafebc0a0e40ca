"""The registry round trip on a temporary sqlite store: register, alias, load
back by ``models:/<name>@champion`` with the trained model's probabilities,
and a promotion history that survives re-promotion."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from contactguard import artifact
from contactguard.errors import ModelError, RegistryError
from contactguard.tracking.config import MlflowConfig
from contactguard.tracking import registry
from contactguard.tracking.runs import stage_run

NAME = "cg-test"


def register(uri: str, model_dir: Path, tags: dict | None = None) -> registry.Registered:
    cfg = MlflowConfig(tracking_uri=uri, experiment="registry-test", registered_model=NAME)
    model = artifact.load(model_dir)
    example = np.zeros((3, len(model.feature_columns)), np.float32)
    with stage_run(cfg, "evaluate"):
        return registry.register_trained(registry.connect(uri), NAME, model, example, {"cv_score": 0.9} | (tags or {}))


def test_champion_uri_loads_a_model_with_the_trained_probabilities(
    registry_uri: str, make_model: Callable, features: np.ndarray
) -> None:
    # given: a trained model registered and promoted
    model_dir, clf = make_model()
    reg = register(registry_uri, model_dir, {"unseen.balanced_accuracy": 0.93})
    client = registry.connect(registry_uri)
    registry.promote(client, NAME, reg.version, reason="test", by="pytest")

    # when: the runner's path, models:/<name>@champion
    fetched = artifact.load(f"models:/{NAME}@champion", registry_uri)

    # then: same probabilities as the sklearn model, metadata and tags intact
    import onnxruntime as ort

    sess = ort.InferenceSession(fetched.onnx_bytes, providers=["CPUExecutionProvider"])
    (proba,) = sess.run(["probabilities"], {"input": features})
    np.testing.assert_allclose(proba[:, 1], clf.predict_proba(features)[:, 1], atol=1e-5)
    meta = json.loads((model_dir / "metadata.json").read_text())
    assert fetched.metadata["thresholds"] == meta["thresholds"]
    assert fetched.metadata["channel_names"] == meta["channel_names"]
    assert fetched.version == reg.version == "1"
    tags = fetched.tags
    assert tags["library"] == "sklearn_gbm" and tags["onnx_sha256"] == meta["onnx_sha256"]
    assert tags["data_hash"] == meta["data_hash"] and float(tags["unseen.balanced_accuracy"]) == 0.93

    # and the generic MLflow loader agrees
    import mlflow

    out = mlflow.pyfunc.load_model(f"models:/{NAME}@champion").predict(features)
    np.testing.assert_allclose(out["probabilities"], proba, atol=1e-6)


def test_promotion_records_the_previous_champion_and_a_history(registry_uri: str, make_model: Callable) -> None:
    client = registry.connect(registry_uri)
    v1 = register(registry_uri, make_model(seed=0)[0]).version
    v2 = register(registry_uri, make_model(seed=1)[0]).version
    assert (v1, v2) == ("1", "2")

    first = registry.promote(client, NAME, v1, reason="first", by="pytest")
    second = registry.promote(client, NAME, v2, reason="better", by="pytest")
    again = registry.promote(client, NAME, v2, reason="noop", by="pytest")
    back = registry.promote(client, NAME, v1, reason="rollback", by="pytest")

    assert (first.previous, second.previous, back.previous) == (None, "1", "2")
    assert not again.changed
    assert registry.alias_version(client, NAME, "champion") == "1"
    v2_tags = client.get_model_version(NAME, "2").tags
    assert v2_tags["previous_champion"] == "1" and v2_tags["succeeded_by"] == "1"
    assert client.get_model_version(NAME, "1").tags["previous_champion"] == "2"
    # the history keeps what the overwritten tags no longer say
    hist = registry.history(client, NAME)
    assert [(e["version"], e["previous"], e["reason"]) for e in hist] == [
        ("1", None, "first"),
        ("2", "1", "better"),
        ("1", "2", "rollback"),
    ]


def test_the_same_model_registered_twice_is_one_version(registry_uri: str, make_model: Callable) -> None:
    model_dir, _ = make_model()
    first = register(registry_uri, model_dir, {"cv_score": 0.8})
    second = register(registry_uri, model_dir, {"cv_score": 0.85})
    assert (first.reused, second.reused) == (False, True)
    assert second.version == first.version
    client = registry.connect(registry_uri)
    assert len(registry.list_versions(client, NAME)) == 1
    assert client.get_model_version(NAME, first.version).tags["cv_score"] == "0.85"


def test_an_altered_artifact_is_refused_on_load(registry_uri: str, make_model: Callable, tmp_path: Path) -> None:
    reg = register(registry_uri, make_model()[0])
    stored = next((tmp_path / "mlartifacts").rglob("model.onnx"))
    stored.write_bytes(stored.read_bytes() + b"\x00")
    with pytest.raises(ModelError, match="sha256"):
        artifact.load(f"models:/{NAME}/{reg.version}", registry_uri)


def test_asking_for_what_is_not_there_is_one_line_saying_what_to_do(registry_uri: str, make_model: Callable) -> None:
    client = registry.connect(registry_uri)
    with pytest.raises(RegistryError, match="not found.*dvc repro"):
        registry.aliases(client, NAME)
    register(registry_uri, make_model()[0])
    with pytest.raises(RegistryError) as err:
        registry.promote(client, NAME, "7", reason="x", by="pytest")
    assert "version 7" in str(err.value) and "contactguard models" in str(err.value)
    with pytest.raises(RegistryError, match="champion not found.*contactguard promote VERSION"):
        artifact.load(f"models:/{NAME}@champion", registry_uri)
    with pytest.raises(RegistryError, match="not usable"):
        registry.promote(client, NAME, "1", alias="latest", reason="x", by="pytest")
