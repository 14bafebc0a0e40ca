"""The configuration: conf/ composes to the committed params.yaml, and bad values
are refused with one line that names the key."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from contactguard.config import compose, load_params, params_from_dict
from contactguard.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_params_yaml_is_the_composition_of_conf() -> None:
    committed = yaml.safe_load((ROOT / "params.yaml").read_text())
    assert committed == compose(conf_dir=ROOT / "conf"), (
        "params.yaml differs from conf/: run 'contactguard config compose'"
    )


def test_committed_params_validate() -> None:
    params = load_params(ROOT / "params.yaml")
    assert params.sim.placements >= 1


@pytest.mark.parametrize("preset", sorted(p.stem for p in (ROOT / "conf/experiment").glob("*.yaml")))
def test_every_experiment_preset_composes_validates_and_takes_effect(preset: str) -> None:
    composed = compose([f"experiment={preset}"], conf_dir=ROOT / "conf")
    params_from_dict(composed, preset)
    wanted = yaml.safe_load((ROOT / "conf/experiment" / f"{preset}.yaml").read_text())

    def leaves(d: dict, prefix: str = "") -> dict:
        out = {}
        for k, v in d.items():
            out.update(leaves(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
        return out

    got = leaves(composed)
    for key, value in leaves(wanted).items():
        assert got[key] == value, f"experiment={preset}: {key} is {got[key]!r}, the preset says {value!r}"


def test_override_reaches_the_typed_config() -> None:
    data = compose(["sim.placements=8"], conf_dir=ROOT / "conf")
    assert params_from_dict(data).sim.placements == 8


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("sim.placements=-1", "sim.placements"),
        ("model.libraries=[sklearn_gbm,catboost]", "model.libraries.1"),
        ("~cv.k", "cv.k"),
        ("+sim.colour=red", "sim.colour"),
        # a force label is read from the ground-truth topic only (issue 13); null for none
        ("source.topics.force=/rig/loadcell", "source.topics"),
    ],
)
def test_bad_value_is_refused_naming_the_key(override: str, key: str) -> None:
    data = compose([override], conf_dir=ROOT / "conf")
    with pytest.raises(ConfigError) as err:
        params_from_dict(data, "params.yaml")
    message = str(err.value)
    assert key in message
    assert "\n" not in message


def test_without_a_force_topic_the_config_is_valid() -> None:
    data = compose(["source.topics.force=null"], conf_dir=ROOT / "conf")
    assert params_from_dict(data).source.topics.force is None


def test_missing_params_file_says_what_to_do(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="contactguard config compose"):
        load_params(tmp_path / "params.yaml")
