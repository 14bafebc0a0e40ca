"""Loading the runner's model: from a folder or the registry, verified by
sha256, refused for another sensor layout — each refusal one line that says
what to do."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from contactguard.decision import Thresholds
from contactguard.errors import ModelError, RegistryError
from contactguard.artifact import load as load_model
from contactguard.online.model import check_layout
from online.conftest import THRESHOLDS, TinyModel


def test_folder_model_loads_with_its_layout_and_thresholds(tiny_model: TinyModel) -> None:
    m = load_model(str(tiny_model.folder))
    assert m.channel_names == tiny_model.channel_names
    assert m.onnx_bytes == tiny_model.onnx_bytes
    assert m.thresholds == Thresholds.from_dict(THRESHOLDS)


def test_tampered_onnx_is_refused(tiny_model: TinyModel, tmp_path: Path) -> None:
    folder = tmp_path / "m"
    shutil.copytree(tiny_model.folder, folder)
    data = bytearray((folder / "model.onnx").read_bytes())
    data[-1] ^= 0xFF
    (folder / "model.onnx").write_bytes(bytes(data))
    with pytest.raises(ModelError, match="sha256") as err:
        load_model(str(folder))
    assert "\n" not in str(err.value) and "re-run train" in str(err.value)


def test_folder_without_recorded_sha_is_refused(tiny_model: TinyModel, tmp_path: Path) -> None:
    folder = tmp_path / "m"
    shutil.copytree(tiny_model.folder, folder)
    meta = json.loads((folder / "metadata.json").read_text())
    del meta["onnx_sha256"]
    (folder / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(ModelError, match="no onnx_sha256"):
        load_model(str(folder))


def test_missing_folder_says_what_to_do(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="train stage"):
        load_model(str(tmp_path / "nope"))


@pytest.mark.parametrize(
    ("stream", "why"),
    [
        (lambda c: c[::-1], "another order"),
        (lambda c: c[:-1], "9 channels against 8"),
        (lambda c: [*c[:-1], "f9_n9"], "channels differ"),
    ],
)
def test_other_sensor_layout_is_refused(tiny_model: TinyModel, stream, why: str) -> None:  # noqa: ANN001
    m = load_model(str(tiny_model.folder))
    check_layout(m, list(tiny_model.channel_names))
    with pytest.raises(ModelError, match=why) as err:
        check_layout(m, stream(list(tiny_model.channel_names)))
    assert "runner.stream.channel_names" in str(err.value) and "\n" not in str(err.value)


def test_registry_champion_and_version_load_verified(registry: str, tiny_model: TinyModel) -> None:
    by_alias = load_model("models:/cg-test@champion", registry)
    by_version = load_model("models:/cg-test/1", registry)
    assert by_alias.version == by_version.version == "1"
    assert by_alias.onnx_bytes == by_version.onnx_bytes
    assert by_alias.channel_names == tiny_model.channel_names
    assert by_alias.features == tiny_model.spec
    assert by_alias.thresholds == Thresholds.from_dict(THRESHOLDS)


def test_registry_sha_mismatch_is_refused(registry: str) -> None:
    from mlflow.tracking import MlflowClient

    client = MlflowClient(registry, registry)
    good = client.get_model_version("cg-test", "1").tags["onnx_sha256"]
    client.set_model_version_tag("cg-test", "1", "onnx_sha256", "0" * 64)
    try:
        with pytest.raises(ModelError, match="does not match"):
            load_model("models:/cg-test@champion", registry)
    finally:
        client.set_model_version_tag("cg-test", "1", "onnx_sha256", good)


@pytest.mark.parametrize(
    ("uri", "fix"),
    [
        ("models:/cg-test@champion-b", "contactguard promote VERSION --alias champion-b"),
        ("models:/cg-test/7", "'contactguard models' lists its versions"),
        ("models:/no-such-model/1", "dvc repro"),
    ],
)
def test_registry_miss_says_what_to_do(registry: str, uri: str, fix: str) -> None:
    """A missing alias is fixed by promoting a version; a missing model by the pipeline."""
    with pytest.raises(RegistryError, match="not in the registry") as err:
        load_model(uri, registry)
    assert fix in str(err.value)
    assert "\n" not in str(err.value)


def test_no_champion_names_the_promote_command(registry: str) -> None:
    from mlflow.tracking import MlflowClient

    client = MlflowClient(registry, registry)
    client.delete_registered_model_alias("cg-test", "champion")
    try:
        with pytest.raises(RegistryError, match=r"'contactguard promote VERSION' \('contactguard models' lists them\)$"):
            load_model("models:/cg-test@champion", registry)
    finally:
        client.set_registered_model_alias("cg-test", "champion", "1")
