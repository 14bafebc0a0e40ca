"""Who moves the registry's aliases, and what a user reads afterwards: a DVC
experiment registers what it trained without moving ``champion``
(``evaluate.promote``), ``contactguard summary`` reads the live registry,
``contactguard models`` shows each version's channel layout, and evaluate
refuses models trained on another sensor layout than the dataset's."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from contactguard.cli import app
from contactguard.errors import ModelError
from contactguard.tracking import registry

from support.world import CHANNELS, train_tiny_model, tune_report

NAME = "contactguard-collision"


def run_stage() -> dict:
    from contactguard.stages import evaluate

    evaluate.main()
    return json.loads(Path("reports/promotion.json").read_text())


def set_promote(root: Path, policy: str) -> None:
    params = yaml.safe_load((root / "params.yaml").read_text())
    params["evaluate"]["promote"] = policy
    (root / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))


def last_line(output: str) -> str:
    return " ".join([line for line in output.splitlines() if line.strip()][-1].split())


def test_an_experiment_registers_what_it_trained_and_leaves_champion_alone(
    make_project: Callable[..., Path], registry_uri: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # given: a workspace run (make run) made the good model champion
    root = make_project({"sklearn_gbm": {"cv": 0.90}})
    assert run_stage()["alias"] == "champion"
    client = registry.connect(registry_uri)
    champion = registry.alias_version(client, NAME, "champion")

    # when: a DVC experiment trains a different model with a better CV score
    monkeypatch.setenv("DVC_EXP_NAME", "wider-trees")
    train_tiny_model(root / "models", "sklearn_gbm", seed=3)
    tune_report(root / "reports/tune/sklearn_gbm.json", 0.95)
    capsys.readouterr()
    promo = run_stage()

    # then: its version is registered and tagged with the experiment, and no alias moved
    new = promo["winner_version"]
    assert new != champion and promo["alias"] == "none"
    assert registry.aliases(client, NAME) == {"champion": champion}
    tags = client.get_model_version(NAME, new).tags
    assert (tags["experiment"], tags["role"], tags["gates_passed"]) == ("wider-trees", "winner", "true")
    assert client.get_model_version(NAME, champion).tags["experiment"] == "workspace"
    said = capsys.readouterr().out
    assert "experiment wider-trees with evaluate.promote=auto, so no alias moved" in said
    assert f"champion stays version {champion}" in said and f"contactguard promote {new}" in said
    history = client.get_model_version(NAME, new).description.split("**History**")[1]
    assert "(the evaluate run; no training run of it in this store); experiment wider-trees" in history
    assert [e["version"] for e in registry.history(client, NAME)] == [champion]

    # when: the experiment is rerun asking for promotion (dvc exp run -S evaluate.promote=always)
    set_promote(root, "always")
    run_stage()

    # then: champion moves, and the history says which run of which experiment moved it
    assert registry.alias_version(client, NAME, "champion") == new
    entry = registry.history(client, NAME)[-1]
    assert (entry["version"], entry["previous"], entry["experiment"]) == (new, champion, "wider-trees")
    assert entry["run_id"] and client.get_run(entry["run_id"]).info.run_name == "evaluate · wider-trees"
    assert f"in run {entry['run_id']} of experiment wider-trees" in client.get_model_version(NAME, new).description
    listing = CliRunner().invoke(app, ["models", "--history"])
    assert listing.exit_code == 0 and "of experiment wider-trees" in " ".join(listing.output.split())


def test_summary_reads_the_live_registry_and_ends_with_what_to_do(
    make_project: Callable[..., Path], registry_uri: str
) -> None:
    # given: two models that pass the gates, evaluated with promotion off: no champion
    root = make_project({"sklearn_gbm": {"cv": 0.90}, "sklearn_hist": {"cv": 0.92, "seed": 1}})
    set_promote(root, "never")
    promo = run_stage()
    versions = promo["versions"]
    cli = CliRunner()

    # then: the summary's last line names the versions that pass and how to promote one, best CV first
    out = cli.invoke(app, ["summary"])
    assert out.exit_code == 0, out.output
    best, other = versions["sklearn_hist"], versions["sklearn_gbm"]
    assert last_line(out.output) == (
        f"next: no version is champion; versions {best} (sklearn_hist), {other} (sklearn_gbm) pass the gates: "
        f"'contactguard promote {best}' (best CV first), then 'contactguard demo'; 'make ui' to compare them"
    )

    # when: a user promotes one by hand
    done = cli.invoke(app, ["promote", other])
    assert done.exit_code == 0, done.output

    # then: the summary (same metrics.json) says it is champion, and points to the demo and the UI
    out = cli.invoke(app, ["summary"])
    assert out.exit_code == 0, out.output
    text = " ".join(out.output.split())
    assert f"champion is version {other} (sklearn_gbm, experiment workspace)" in text
    assert f"models:/{NAME}@champion" in text
    assert last_line(out.output) == (
        f"next: 'contactguard demo' to hear version {other} on an unseen session, "
        "'make ui' to browse the runs and versions (http://127.0.0.1:5000)"
    )
    row = next(line for line in out.output.splitlines() if line.startswith("sklearn_gbm"))
    assert "champion" in row


def test_summary_with_an_empty_registry_says_so_and_points_to_make_run(
    make_project: Callable[..., Path], tmp_path: Path
) -> None:
    make_project({"sklearn_gbm": {"cv": 0.9}})
    run_stage()
    (tmp_path / "mlflow.db").unlink()
    out = CliRunner().invoke(app, ["summary"])
    assert out.exit_code == 0, out.output
    assert "sklearn_gbm" in out.output  # the last evaluation's figures still show
    assert "holds no model version yet" in last_line(out.output) and "'make run'" in last_line(out.output)


def test_models_shows_each_versions_channel_layout(
    make_project: Callable[..., Path], registry_uri: str
) -> None:
    # given: a 9-channel version, then a 12-channel one trained on another rig
    root = make_project({"sklearn_gbm": {"cv": 0.90}})
    run_stage()
    twelve = [f"f{i}_n{j}" for i in range(4) for j in range(3)]
    train_tiny_model(root / "models", "sklearn_gbm", seed=2, channel_names=twelve)
    spec = json.loads((root / "data/processed/dataset.json").read_text())
    (root / "data/processed/dataset.json").write_text(json.dumps(spec | {"channel_names": twelve}))
    run_stage()
    # a version registered before versions carried the tag: its layout comes from its MLmodel metadata
    registry.connect(registry_uri).delete_model_version_tag(NAME, "1", "layout")

    # when
    out = CliRunner().invoke(app, ["models"])

    # then: each row says how many channels and features its version takes, and the mix is pointed out
    assert out.exit_code == 0, out.output
    rows = {line.split()[0]: line for line in out.output.splitlines() if line.strip()[:1].isdigit()}
    assert "9ch/3f" in rows["1"] and "12ch/3f" in rows["2"]
    assert "they differ here" in out.output
    assert registry.connect(registry_uri).get_model_version(NAME, "2").tags["layout"] == "12 channels, 3 features"


def test_models_shows_each_versions_unseen_figures_from_its_evaluate_run(
    make_project: Callable[..., Path], registry_uri: str
) -> None:
    # given: a version registered by the evaluate stage
    make_project({"sklearn_gbm": {"cv": 0.90}})
    run_stage()
    client = registry.connect(registry_uri)
    run = client.get_run(client.get_model_version(NAME, "1").tags["evaluate_run"])

    # when
    out = CliRunner().invoke(app, ["models"])

    # then: its row holds the figures its evaluate run logged, not "-"
    assert out.exit_code == 0, out.output
    row = next(line for line in out.output.splitlines() if line.strip().startswith("1 "))
    assert f"{run.data.metrics['unseen.balanced_accuracy']:.3f}" in row
    assert f"{run.data.metrics['unseen.false_alarms_per_min']:.2f}" in row


def test_evaluate_refuses_a_model_trained_on_another_layout_than_the_dataset(
    make_project: Callable[..., Path], registry_uri: str
) -> None:
    # given: models and a table of the same feature names, but a dataset built from 12 channels
    root = make_project({"sklearn_gbm": {"cv": 0.90}})
    spec_path = root / "data/processed/dataset.json"
    spec = json.loads(spec_path.read_text())
    spec_path.write_text(json.dumps(spec | {"channel_names": CHANNELS + ["f3_n0", "f3_n1", "f3_n2"]}))

    # when / then: one line naming the model, the dataset, and what to do; nothing written or registered
    with pytest.raises(ModelError) as err:
        run_stage()
    message = str(err.value)
    assert "\n" not in message
    assert "models/sklearn_gbm" in message and "data/processed/dataset.json" in message
    assert "9 channels against 12" in message and "dvc repro train" in message
    assert not (root / "reports/metrics.json").exists()
    # and through the command line: exit status 2 (a user error), no traceback
    import subprocess
    import sys

    done = subprocess.run(
        [sys.executable, "-c", "from contactguard.cli import main; main()", "stage", "evaluate"],
        capture_output=True, text=True, cwd=root, timeout=300,
    )
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "9 channels against 12" in done.stderr.strip().splitlines()[-1]

    # a feature spec that differs (same channels and columns) is refused too
    spec_path.write_text(json.dumps(spec | {"features": {"kind": "other"}}))
    with pytest.raises(ModelError, match=r"the feature spec differs \(kind\)"):
        run_stage()
