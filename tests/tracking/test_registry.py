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
    # the runner's plausibility range survives the registry (MLmodel metadata) as a mapping
    assert fetched.meta.wavelength_range_nm == meta["wavelength_range_nm"] == {"min": [1531.2, 1543.6, 1555.1], "max": [1538.9, 1550.8, 1562.3]}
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
    # each version's role, and its description's history lines, say what happened to it
    v1_mv, v2_mv = client.get_model_version(NAME, "1"), client.get_model_version(NAME, "2")
    assert (v1_mv.tags["role"], v2_mv.tags["role"]) == ("champion", "former-champion")
    v2_history = v2_mv.description.split("**History**")[1]
    assert ": champion (was version 1), by pytest: better" in v2_history
    assert "no longer champion, succeeded by version 1 (by pytest)" in v2_history
    assert v1_mv.description.split("**History**")[1].count("champion (was") == 2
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


def _one_line(err: pytest.ExceptionInfo[BaseException]) -> str:
    msg = str(err.value)
    assert "\n" not in msg and "Traceback" not in msg
    return msg


def test_a_version_whose_onnx_artifact_was_deleted_is_one_line_naming_it(registry_uri: str, make_model: Callable, tmp_path: Path) -> None:
    """Given a registered version whose model.onnx was deleted from the store,
    loading it names the version and the file instead of a FileNotFoundError."""
    reg = register(registry_uri, make_model()[0])
    next((tmp_path / "mlartifacts").rglob("model.onnx")).unlink()
    with pytest.raises(ModelError) as err:
        artifact.load(f"models:/{NAME}/{reg.version}", registry_uri)
    msg = _one_line(err)
    assert f"model {NAME} version {reg.version}" in msg and "model.onnx is missing" in msg and "re-register" in msg


def test_a_version_whose_mlmodel_is_not_yaml_is_one_line_naming_it(registry_uri: str, make_model: Callable, tmp_path: Path) -> None:
    reg = register(registry_uri, make_model()[0])
    next((tmp_path / "mlartifacts").rglob("MLmodel")).write_text("flavors: {onnx: [unclosed\n  data: model.onnx\n")
    with pytest.raises(ModelError) as err:
        artifact.load(f"models:/{NAME}/{reg.version}", registry_uri)
    msg = _one_line(err)
    assert f"model {NAME} version {reg.version}" in msg and "MLmodel file is not valid YAML (line" in msg


def _refused_onnx() -> bytes:
    """A well-formed ONNX model (onnx.checker accepts it) that ONNX Runtime refuses: an op no runtime knows."""
    import onnx
    from onnx import TensorProto, helper

    node = helper.make_node("NoSuchOp", ["input"], ["probabilities"], domain="com.example")
    graph = helper.make_graph(
        [node], "refused",
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, [None, 4])],
        [helper.make_tensor_value_info("probabilities", TensorProto.FLOAT, [None, 2])],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17), helper.make_opsetid("com.example", 1)])
    onnx.checker.check_model(model)
    return model.SerializeToString()


def test_an_onnx_file_onnx_runtime_refuses_is_one_line_naming_the_file(registry_uri: str, make_model: Callable, tmp_path: Path) -> None:
    """Given a valid ONNX that ONNX Runtime refuses, in a folder and as a
    registered version (its sha256 recorded, so it passes verification),
    the message names the file and the version."""
    import dataclasses
    import hashlib

    import yaml

    folder = make_model()[0]
    reg = register(registry_uri, folder)
    bad = _refused_onnx()
    meta = artifact.read_metadata(folder)
    artifact.write_model(folder, bad, dataclasses.replace(meta, onnx_sha256=""))
    with pytest.raises(ModelError) as err:
        artifact.load(folder)
    msg = _one_line(err)
    assert str(folder / "model.onnx") in msg and "ONNX Runtime refuses it" in msg

    stored = next((tmp_path / "mlartifacts").rglob("model.onnx"))
    stored.write_bytes(bad)
    sha = hashlib.sha256(bad).hexdigest()
    mlmodel_path = stored.parent / "MLmodel"
    mlmodel = yaml.safe_load(mlmodel_path.read_text())
    mlmodel["metadata"]["onnx_sha256"] = sha
    mlmodel_path.write_text(yaml.safe_dump(mlmodel))
    registry.connect(registry_uri).set_model_version_tag(NAME, reg.version, "onnx_sha256", sha)
    with pytest.raises(ModelError) as err:
        artifact.load(f"models:/{NAME}/{reg.version}", registry_uri)
    msg = _one_line(err)
    assert f"model {NAME} version {reg.version} (model.onnx)" in msg and "ONNX Runtime refuses it" in msg and "NoSuchOp" in msg


def test_a_model_whose_regressors_read_inputs_of_their_own_registers_without_its_training_run(
    registry_uri: str, tmp_path: Path, features: np.ndarray
) -> None:
    """A model trained in another store (no training run here to register from)
    is logged by the evaluate stage with an example of its whole input: the
    classifier's features, then the columns only its regressors read."""
    import pandas as pd
    from skl2onnx import to_onnx
    from skl2onnx.common.data_types import FloatTensorType
    from sklearn.ensemble import GradientBoostingClassifier

    from contactguard.artifact import ModelMetadata, write_model
    from contactguard.evaluation.publish import input_example
    from contactguard.learners.base import Knobs
    from contactguard.learners.regressor import Regressor, merge_outputs, onnx_values

    # given: a classifier on 4 features and a force regressor on those and a fifth column
    x = features
    extra = np.abs(x[:, :1]) + 0.1
    clf = GradientBoostingClassifier(n_estimators=10, max_depth=2, random_state=0).fit(x, (x[:, 0] > 0).astype(int))
    onx = to_onnx(clf, initial_types=[("input", FloatTensorType([None, 4]))], options={id(clf): {"zipmap": False}}, target_opset={"": 17, "ai.onnx.ml": 3})
    wide = np.hstack([x, extra]).astype(np.float32)
    force = Regressor("sklearn_gbm", Knobs(n_estimators=10, max_depth=2, learning_rate=0.3), transform="sqrt").fit(wide, 2.0 * extra[:, 0])
    merged = merge_outputs(onx, {"force": force.to_onnx("force")})
    columns = [f"x{i}" for i in range(4)]
    meta = ModelMetadata(
        library="sklearn_gbm", feature_columns=columns, regressor_columns=["cable"], channel_names=["f0_n0", "f1_n0", "f2_n0"],
        features={"kind": "raw"}, params={"n_estimators": 10}, data_hash="e" * 16, fit_time_s=0.5,
        thresholds={"on": 0.6, "off": 0.4, "min_hold_s": 0.25}, targets={"force": {"unit": "N", "label": "gt_force_n"}},
    )
    d = tmp_path / "elsewhere" / "sklearn_gbm"
    write_model(d, merged.SerializeToString(), meta)
    table = pd.DataFrame(wide, columns=[*columns, "cable"])
    table.loc[0, "cable"] = np.nan  # a sample without a motor state: not an example

    # when: the evaluate stage's example, and registration with no training run in the store
    model = artifact.load(d)
    example = input_example(table, model)
    cfg = MlflowConfig(tracking_uri=registry_uri, experiment="registry-test", registered_model=NAME)
    with stage_run(cfg, "evaluate"):
        reg = registry.register_trained(registry.connect(registry_uri), NAME, model, example, {})

    # then: five whole rows, and the registered version computes the force as the folder does
    np.testing.assert_array_equal(example, wide[1:6])
    fetched = artifact.load(f"models:/{NAME}/{reg.version}", registry_uri)
    np.testing.assert_allclose(onnx_values(fetched.onnx_bytes, wide, "force"), force.predict(wide), atol=1e-3)
