"""The configuration: conf/ composes to the committed params.yaml, and bad values
are refused with one line that names the key."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from contactguard.cli import GO_BACK, app, experiment_in_workspace
from contactguard.config import compose, load_params, params_from_dict
from contactguard.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_params_yaml_is_the_composition_of_conf() -> None:
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    composed = compose(conf_dir=ROOT / "conf")
    if params != composed and experiment_in_workspace(ROOT):
        # a 'dvc exp run -S' applied to the workspace rewrote params.yaml, not conf/: what
        # must agree is the committed params.yaml and conf/ (as committed: unchanged)
        shown = subprocess.run(["git", "show", "HEAD:params.yaml"], cwd=ROOT, capture_output=True, text=True, check=True)
        params = yaml.safe_load(shown.stdout)
    assert params == composed, "params.yaml differs from conf/: run 'contactguard config compose'"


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


def test_a_refused_experiment_names_the_override_not_conf(monkeypatch: pytest.MonkeyPatch) -> None:
    # dvc exp run sets DVC_EXP_NAME for the stages it runs; the value came from -S, not conf/
    monkeypatch.setenv("DVC_EXP_NAME", "sappy-dace")
    with pytest.raises(ConfigError) as err:
        params_from_dict(compose(["sim.placements=-1"], conf_dir=ROOT / "conf"), "params.yaml")
    message = str(err.value)
    assert message.startswith("params.yaml: sim.placements ") and "(got -1)" in message
    assert "dvc exp run -S sim.placements=" in message and "git restore params.yaml" in message
    assert "fix it in conf/" not in message


@pytest.mark.parametrize(("typo", "meant"), [("sim.placments=3", "sim.placements"), ("modle.libraries=[xgboost]", "model.libraries")])
def test_a_mistyped_key_gets_a_suggestion(typo: str, meant: str) -> None:
    with pytest.raises(ConfigError, match=rf"Could not override .*\(did you mean {meant}\?\)$"):
        compose([typo], conf_dir=ROOT / "conf")


def test_config_check_tries_overrides_before_an_experiment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)
    ok = CliRunner().invoke(app, ["config", "check", "sim.placements=8"])
    assert ok.exit_code == 0 and "dvc exp run -S 'sim.placements=8'" in ok.output
    bad = CliRunner().invoke(app, ["config", "check", "sim.placements=-1"])
    assert bad.exit_code != 0 and "sim.placements" in str(bad.exception) and "fix the override" in str(bad.exception)


def test_config_check_says_the_workspace_holds_an_experiment_and_how_to_go_back(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    if shutil.which("git") is None:
        pytest.skip("needs git")
    # given a committed project whose params.yaml a 'dvc exp run -S sim.placements=8' rewrote
    shutil.copytree(ROOT / "conf", tmp_path / "conf")
    shutil.copy(ROOT / "params.yaml", tmp_path / "params.yaml")
    git = ["git", "-c", "user.name=t", "-c", "user.email=t@example.org"]
    subprocess.run(["git", "init", "-q"], cwd=tmp_path, check=True)
    subprocess.run([*git, "add", "."], cwd=tmp_path, check=True)
    subprocess.run([*git, "commit", "-qm", "baseline"], cwd=tmp_path, check=True)
    monkeypatch.chdir(tmp_path)
    assert CliRunner().invoke(app, ["config", "check"]).exit_code == 0
    params = yaml.safe_load((tmp_path / "params.yaml").read_text())
    params["sim"]["placements"] = 8
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    # when checked: it names the key and both values, and says how to go back or keep it
    out = CliRunner().invoke(app, ["config", "check"])
    message = str(out.exception)
    assert out.exit_code != 0 and "experiment's params" in message
    assert "sim.placements: 8 (conf/ 5)" in message and GO_BACK in message and "contactguard config compose" in message
    # and once that params.yaml is committed with conf/ edited beside it, it is no experiment: compose
    subprocess.run([*git, "commit", "-qam", "params by hand"], cwd=tmp_path, check=True)
    (tmp_path / "conf" / "note.txt").write_text("edited\n")
    subprocess.run([*git, "add", "conf"], cwd=tmp_path, check=True)
    out = CliRunner().invoke(app, ["config", "check"])
    assert out.exit_code != 0 and "run 'contactguard config compose'" in str(out.exception)
    assert "experiment's params" not in str(out.exception)
