"""The evaluate stage end to end on tiny real models and a temporary registry:
figures, metrics.json, the winner's alias and why, the model card, and the
commands a user runs afterwards."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

from contactguard.cli import app
from contactguard.errors import ContactguardError, RegistryError
from contactguard.tracking import registry
from contactguard.evaluation import publish
from contactguard.evaluation.publish import FIGURE_TAGS

from support.world import LAG_SAMPLES, RATE_HZ, tune_report

NAME = "contactguard-collision"


def run_stage() -> tuple[dict, dict]:
    from contactguard.stages import evaluate

    evaluate.main()
    return json.loads(Path("reports/metrics.json").read_text()), json.loads(Path("reports/promotion.json").read_text())


def test_winner_becomes_champion_a_failing_winner_only_candidate(
    make_project: Callable[..., Path], registry_uri: str, capsys: pytest.CaptureFixture[str]
) -> None:
    # given: a good model with the better CV score and a model trained on noise
    root = make_project({"sklearn_gbm": {"cv": 0.90}, "sklearn_hist": {"cv": 0.80, "noise": True, "seed": 1}})

    # when
    metrics, promo = run_stage()

    # then: every library evaluated overall, per kind, and against ground truth where recorded
    good, noise = metrics["sklearn_gbm"], metrics["sklearn_hist"]
    assert good["overall"]["balanced_accuracy"] > 0.9 and noise["overall"]["balanced_accuracy"] < 0.7
    assert set(good["by_kind"]) == {"abs", "gelatin", "hand"}
    assert set(good["ground_truth"]["by_kind"]) == {"abs", "gelatin"}  # the hand session has no truth
    assert good["overall"]["n_events"] == 7 and good["overall"]["missed_share"] == 0.0
    # the strain shows the contact before the lagging camera label does; the truth sees no lag
    assert good["overall"]["latency_median_ms"] == pytest.approx(-LAG_SAMPLES / RATE_HZ * 1000)
    assert good["ground_truth"]["overall"]["latency_median_ms"] == pytest.approx(0.0)
    # the camera's known lag, measured against the truth
    assert metrics["vision_labels"]["overall"]["latency_median_ms"] == pytest.approx(LAG_SAMPLES / RATE_HZ * 1000)
    # a kind whose sessions recorded truth has its event figures against it, the vision ones beside them;
    # overall mixes in the hand session (no truth), so its events stay against the vision labels, and say so
    abs_ = good["by_kind"]["abs"]
    assert abs_["events_vs_ground_truth"] == 1 and good["overall"]["events_vs_ground_truth"] == 0
    assert abs_["latency_median_ms"] == pytest.approx(0.0)
    assert abs_["latency_median_ms_vision"] == pytest.approx(-LAG_SAMPLES / RATE_HZ * 1000)
    assert abs_["n_events"] == abs_["n_events_vision"] == 3
    # every headline figure carries its 95 % interval, around the point value
    o = good["overall"]
    assert o["missed_share_ci95"] == pytest.approx([0.0, 0.354], abs=1e-3)  # Wilson of 0 missed of 7
    for key in ("balanced_accuracy", "false_alarms_per_min", "latency_median_ms", "latency_p95_ms"):
        lo, hi = o[f"{key}_ci95"]
        assert lo <= o[key] <= hi, key
    assert "balanced_accuracy_ci95" not in abs_  # one session: nothing to resample
    assert (good["winner"], good["champion"], good["gates_passed"], noise["gates_passed"]) == (1, 1, 1, 0)
    assert promo["alias"] == "champion" and promo["winner"] == "sklearn_gbm"
    # DVC's one metrics file: the champion, the winner's headline figures, every library's
    # unseen balanced accuracy; short keys, the same numbers as metrics.json
    summary = json.loads((root / "reports/summary_metrics.json").read_text())
    assert set(summary) == {"champion", "winner", "cv", "bacc", "fa_min", "missed", "p95_ms", "gbm", "hist"}
    assert (summary["champion"], summary["winner"]) == ("gbm", "gbm")
    assert summary["cv"] == 0.9 and summary["bacc"] == round(o["balanced_accuracy"], 4)
    assert summary["missed"] == 0.0 and summary["p95_ms"] == round(o["latency_p95_ms"], 1)
    assert summary["fa_min"] == round(o["false_alarms_per_min"], 3)
    assert summary["hist"] == {"bacc": round(noise["overall"]["balanced_accuracy"], 4)}

    client = registry.connect(registry_uri)
    champion = registry.alias_version(client, NAME, "champion")
    assert champion == str(good["version"]) == str(metrics["registry"]["champion_version"])
    mv = client.get_model_version(NAME, champion)
    tags = mv.tags
    # the tags a person filters on, and the headline figures with their intervals
    assert set(tags) == set(registry.VERSION_TAGS) | {t for t in FIGURE_TAGS if not t.startswith("oof.")}
    lo, hi = o["false_alarms_per_min_ci95"]
    assert tags["unseen.false_alarms_per_min"] == f"{o['false_alarms_per_min']:.2f} [{lo:.2f}, {hi:.2f}]"
    assert client.get_run(tags["evaluate_run"]).data.metrics["unseen.false_alarms_per_min_ci95_hi"] == hi
    assert (tags["library"], tags["gates_passed"], tags["role"], tags["experiment"]) == ("sklearn_gbm", "true", "champion", "workspace")
    assert tags["layout"] == "9 channels, 3 features"
    assert client.get_model_version(NAME, str(noise["version"])).tags["gates_passed"] == "false"
    lo, hi = o["balanced_accuracy_ci95"]
    assert f"| balanced accuracy | {o['balanced_accuracy']:.3f} | [{lo:.3f}, {hi:.3f}] |" in mv.description
    assert "CV (grouped) 0.9000" in mv.description and "champion (was none), by evaluate stage in run" in mv.description
    assert client.get_run(tags["evaluate_run"]).data.metrics["cv_score"] == 0.90
    assert "contactguard promote" in client.get_registered_model(NAME).description

    figures = sorted(p.name for p in (root / "reports/figures/evaluate").iterdir())
    assert figures == ["confusion.png", "per_kind.png", "roc.png", "timeline_sklearn_gbm.png", "timeline_sklearn_hist.png"]
    roc = json.loads((root / "reports/plots/evaluate/roc/sklearn_gbm.json").read_text())
    assert roc[0] == {"fpr": 0.0, "tpr": 0.0, "threshold": 1.0} and roc[-1]["tpr"] == 1.0
    card = (root / "reports/model_card.md").read_text()
    assert "Status: **champion**" in card and "alarm on at P >= 0.600" in card and "hand" in card
    assert f"{o['false_alarms_per_min']:.2f} [{o['false_alarms_per_min_ci95'][0]:.2f}, " in card
    assert "Event figures against the vision labels" in card and "33 ms at 30 Hz" in card

    # when: tuning now claims the noise model is better
    tune_report(root / "reports/tune/sklearn_hist.json", 0.99)
    capsys.readouterr()
    metrics2, promo2 = run_stage()

    # then: it is only candidate, the stage says why, and the champion stays
    said = capsys.readouterr().out
    assert "is candidate, not champion: balanced accuracy" in said
    assert f"champion stays version {champion} (sklearn_gbm)" in said
    assert promo2["alias"] == "candidate" and promo2["gate_failures"][0].startswith("balanced accuracy")
    assert registry.alias_version(client, NAME, "champion") == champion
    assert registry.alias_version(client, NAME, "candidate") == str(metrics2["sklearn_hist"]["version"])
    summary2 = json.loads((root / "reports/summary_metrics.json").read_text())
    assert (summary2["champion"], summary2["winner"], summary2["cv"]) == ("gbm", "hist", 0.99)  # the champion stays
    # the unchanged models were not registered again
    assert metrics2["sklearn_gbm"]["version"] == good["version"] and len(registry.list_versions(client, NAME)) == 2
    assert [e["version"] for e in registry.history(client, NAME)] == [champion]

    # and a user sees it in the summary
    cli = CliRunner()
    out = cli.invoke(app, ["summary"])
    assert out.exit_code == 0, out.output
    assert "sklearn_gbm" in out.output and "champion" in out.output and "candidate" in out.output
    assert "vision_labels" not in out.output
    # the interval under each value: balanced accuracy's bootstrap and the Wilson interval of 0 missed of 7
    lo, hi = o["balanced_accuracy_ci95"]
    assert f"[{lo:.2f},{hi:.2f}]".replace("0.", ".") in out.output and "[0,35%]" in out.output
    assert "only 3 unseen sessions" in out.output

    # the candidate cannot be made champion by hand without --force; with it, it is recorded
    candidate = str(metrics2["sklearn_hist"]["version"])
    refused = cli.invoke(app, ["promote", candidate])
    assert isinstance(refused.exception, RegistryError) and "--force" in str(refused.exception)
    done = cli.invoke(app, ["promote", candidate, "--force", "--reason", "operator's call"])
    assert done.exit_code == 0 and f"now version {candidate}" in done.output and f"was version {champion}" in done.output
    listing = cli.invoke(app, ["models", "--history"])
    assert listing.exit_code == 0 and "operator's call" in listing.output


def test_a_library_whose_out_of_fold_alarms_fail_the_gates_does_not_win(
    make_project: Callable[..., Path], capsys: pytest.CaptureFixture[str]
) -> None:
    # given: two good models; the one with the better CV score raised 5 false
    # alarms a minute out of fold, on placements it had not seen
    quiet = {
        "balanced_accuracy": 0.95, "false_alarms_per_min": 0.4, "false_alarms_per_min_ci95": [0.1, 1.0],
        "missed_share": 0.0, "latency_p95_ms": 120.0,
        "by_kind": {"placement": {"balanced_accuracy": 0.95, "n_events": 60.0}},
    }
    noisy = quiet | {"false_alarms_per_min": 5.0, "false_alarms_per_min_ci95": [3.9, 6.3]}
    make_project({
        "sklearn_gbm": {"cv": 0.90, "out_of_fold": quiet},
        "sklearn_hist": {"cv": 0.95, "seed": 1, "out_of_fold": noisy},
    })

    # when
    metrics, promo = run_stage()

    # then: the quiet one wins and is champion; the report says why the other could not
    assert promo["winner"] == "sklearn_gbm" and promo["alias"] == "champion"
    assert promo["cv_gates"]["eligible"] == ["sklearn_gbm"]
    assert promo["cv_gates"]["failures_by_library"]["sklearn_hist"] == ["false alarms per minute 5 > 1"]
    assert (metrics["sklearn_hist"]["cv_gates_passed"], metrics["sklearn_gbm"]["cv_gates_passed"]) == (0, 1)
    assert metrics["sklearn_hist"]["out_of_fold"]["false_alarms_per_min"] == 5.0
    assert "sklearn_hist may not win: out of fold, false alarms per minute 5 > 1" in capsys.readouterr().out
    out = CliRunner().invoke(app, ["summary"])
    assert out.exit_code == 0, out.output
    text = " ".join(out.output.split())
    assert "sklearn_gbm 0.40 [0.10,1.00], sklearn_hist 5.00 [3.90,6.30];" in text and "; may win: sklearn_gbm" in text


def test_of_the_libraries_that_pass_the_gates_the_one_that_warns_sooner_wins(
    make_project: Callable[..., Path], registry_uri: str
) -> None:
    # given: two quiet models; the better CV score is 40 ms slower to warn out of fold (against the camera)
    quiet = {
        "balanced_accuracy": 0.95, "false_alarms_per_min": 0.4, "missed_share": 0.0, "latency_p95_ms": 60.0,
        "by_kind": {"placement": {"balanced_accuracy": 0.95, "n_events": 60.0}},
    }
    make_project({
        "sklearn_gbm": {"cv": 0.95, "out_of_fold": quiet | {"latency_p95_ms_vision": 120.0}},
        "sklearn_hist": {"cv": 0.94, "seed": 1, "out_of_fold": quiet | {"latency_p95_ms_vision": 80.0}},
    })

    # when
    metrics, promo = run_stage()

    # then: the quicker one wins, and the registry and the model card say by which rule
    assert promo["winner"] == "sklearn_hist" and promo["alias"] == "champion"
    client = registry.connect(registry_uri)
    (entry,) = registry.history(client, NAME)
    assert entry["reason"].startswith("the shortest out-of-fold p95 detection latency (80 ms against the vision labels), then the best")
    card = Path("reports/model_card.md").read_text()
    assert "the winner is the one with the shortest out-of-fold p95 detection latency, then the best cross-validated score" in card
    assert promo["rank_by"] == ["latency_p95_ms", "cv"]


def test_with_no_library_passing_out_of_fold_the_best_cv_score_wins(make_project: Callable[..., Path]) -> None:
    noisy = {"balanced_accuracy": 0.95, "false_alarms_per_min": 5.0, "missed_share": 0.0, "latency_p95_ms": 120.0}
    make_project({
        "sklearn_gbm": {"cv": 0.90, "out_of_fold": noisy},
        "sklearn_hist": {"cv": 0.95, "seed": 1},  # no out-of-fold figures: not measured
    })
    _, promo = run_stage()
    assert promo["winner"] == "sklearn_hist" and promo["cv_gates"]["eligible"] == []
    assert promo["cv_gates"]["failures_by_library"]["sklearn_hist"][0].startswith("out-of-fold figures not measured")


def test_summary_before_the_pipeline_ran_is_one_line_saying_what_to_do(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    out = CliRunner().invoke(app, ["summary"])
    assert isinstance(out.exception, ContactguardError)
    message = str(out.exception)
    assert "has not been run yet" in message and "make run" in message and "\n" not in message


def test_models_without_a_registry_says_to_run_the_pipeline(make_project: Callable[..., Path], tmp_path: Path) -> None:
    make_project({"sklearn_gbm": {"cv": 0.9}})
    (tmp_path / "mlflow.db").unlink()
    out = CliRunner().invoke(app, ["models"])
    assert isinstance(out.exception, RegistryError) and "run the pipeline" in str(out.exception)


def test_each_library_run_holds_its_figures_and_a_few_metrics_under_one_pipeline_parent(
    make_project: Callable[..., Path], registry_uri: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    import mlflow

    # given: two libraries evaluated by a DVC experiment
    make_project({"sklearn_gbm": {"cv": 0.90}, "sklearn_hist": {"cv": 0.80, "seed": 1}})
    monkeypatch.setenv("DVC_EXP_NAME", "exp-one")

    # when
    metrics, _ = run_stage()

    # then: one evaluate run named after the pipeline, a child per library under it
    client = mlflow.MlflowClient()
    found = mlflow.search_runs(search_all_experiments=True, output_format="list")
    (parent,) = [r for r in found if r.info.run_name == "evaluate · exp-one"]
    children = {r.data.tags["library"]: r for r in found if r.data.tags.get("mlflow.parentRunId") == parent.info.run_id}
    assert set(children) == {"sklearn_gbm", "sklearn_hist"}
    gbm = children["sklearn_gbm"]
    assert gbm.info.run_name == "evaluate-sklearn_gbm · exp-one" and gbm.data.tags["pipeline"] == "exp-one"
    # the figures people compare as metrics, every figure in metrics.json
    overall = metrics["sklearn_gbm"]["overall"]
    assert gbm.data.metrics["unseen.balanced_accuracy"] == pytest.approx(overall["balanced_accuracy"])
    assert gbm.data.metrics["unseen.false_alarms_per_min"] == pytest.approx(overall["false_alarms_per_min"])
    assert gbm.data.metrics["cv_score"] == pytest.approx(0.90)
    # a few figures, each with its interval's bounds beside it (none for roc_auc and f1)
    assert {k.removesuffix("_ci95_lo").removesuffix("_ci95_hi") for k in gbm.data.metrics} <= (
        {f"unseen.{k}" for k in publish.LOGGED} | {"cv_score", "fit_time_s"}
    )
    lo, hi = overall["balanced_accuracy_ci95"]
    assert (gbm.data.metrics["unseen.balanced_accuracy_ci95_lo"], gbm.data.metrics["unseen.balanced_accuracy_ci95_hi"]) == (lo, hi)
    logged = json.loads(Path(mlflow.artifacts.download_artifacts(run_id=gbm.info.run_id, artifact_path="metrics.json")).read_text())
    assert logged["overall"]["n_events"] == overall["n_events"] and set(logged["by_kind"]) == {"abs", "gelatin", "hand"}
    # each library's timeline on its own run, the figures comparing the libraries on the parent
    assert [a.path for a in client.list_artifacts(gbm.info.run_id, "figures")] == ["figures/timeline_sklearn_gbm.png"]
    # and as an image the run page shows
    assert any(a.path.startswith("images/timeline") for a in client.list_artifacts(gbm.info.run_id, "images"))
    shared = {a.path for a in client.list_artifacts(parent.info.run_id, "figures")}
    assert shared == {"figures/roc.png", "figures/confusion.png", "figures/per_kind.png"}
    assert len(parent.data.metrics) <= 10


def test_summary_says_how_hard_the_cm_pressed_when_the_winners_alarm_sounded() -> None:
    from contactguard.cli.summary import summary_notes

    force = {"detection_force_median_n": 0.052, "detection_force_median_n_ci95": [0.04, 0.06], "detection_force_p90_n": 0.31}
    metrics = {
        "lightgbm": {"cv_score": 0.9, "winner": 1, "overall": force},
        "xgboost": {"cv_score": 0.8, "winner": 0, "overall": {**force, "detection_force_median_n": 9.0}},
    }
    notes = summary_notes(metrics).splitlines()
    assert "force at the alarm (lightgbm): median 0.052 [0.040,0.060] N, p90 0.310 N: how hard the CM pressed when it sounded" in notes
    assert not any("xgboost" in n for n in notes)
    # no force topic recorded: no line rather than a made-up figure
    assert not any("force at the alarm" in n for n in summary_notes({"lightgbm": {"cv_score": 0.9, "winner": 1, "overall": {}}}).splitlines())
