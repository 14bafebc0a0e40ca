"""The winner is chosen on the offline sessions alone (out-of-fold events and
cross-validation); the gates decide whether it may be champion, and say why not."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pydantic import ValidationError

from contactguard.errors import ContactguardError
from contactguard.evaluation.config import EvaluateConfig, GatesConfig
from contactguard.evaluation.selection import (
    CvScore,
    choose_winner,
    cv_gate_failures,
    gate_failures,
    out_of_fold_figures,
    read_cv_score,
    rule_reason,
)

# within every default gate (issue 12: FA <= 1/min, missed <= 2 %, p95 <= 150 ms, bal. acc. >= 0.9 for every kind)
GOOD = {
    "overall": {"balanced_accuracy": 0.93, "false_alarms_per_min": 0.5, "missed_share": 0.01, "latency_p95_ms": 120.0},
    "by_kind": {"abs": {"balanced_accuracy": 0.95, "n_events": 40.0}, "hand": {"balanced_accuracy": 0.92, "n_events": 30.0}},
}


def score(lib: str, mean: float, std: float | None = 0.01) -> CvScore:
    return CvScore(lib, "grouped", mean, std, {})


def test_a_good_model_passes_every_gate() -> None:
    assert gate_failures(GOOD, GatesConfig()) == []


@pytest.mark.parametrize(
    ("key", "value", "phrase"),
    [
        ("balanced_accuracy", 0.89, "balanced accuracy 0.89 < 0.9"),
        ("false_alarms_per_min", 1.1, "false alarms per minute 1.1 > 1"),
        ("missed_share", 0.025, "missed contact share 0.025 > 0.02"),
        ("latency_p95_ms", 151.0, "p95 detection latency (ms) 151 > 150"),
    ],
)
def test_each_failed_gate_is_named_with_its_value_and_bound(key: str, value: float, phrase: str) -> None:
    metrics = {"overall": GOOD["overall"] | {key: value}, "by_kind": {}}
    assert gate_failures(metrics, GatesConfig()) == [phrase]


def test_an_unmeasured_figure_fails_its_gate() -> None:
    metrics = {"overall": {k: v for k, v in GOOD["overall"].items() if k != "latency_p95_ms"}, "by_kind": {}}
    (failure,) = gate_failures(metrics, GatesConfig())
    assert "could not be measured" in failure


def test_a_gate_set_to_null_is_not_checked_and_the_kind_gate_names_the_kind() -> None:
    deaf_to_hands = GOOD["by_kind"] | {"hand": {"balanced_accuracy": 0.7, "n_events": 30.0}}
    metrics = {"overall": GOOD["overall"] | {"balanced_accuracy": 0.1}, "by_kind": deaf_to_hands}
    gates = GatesConfig(min_balanced_accuracy=None, min_kind_balanced_accuracy=0.8)
    assert gate_failures(metrics, gates) == ["balanced accuracy on hand 0.7 < 0.8"]


def test_by_default_every_kind_must_reach_balanced_accuracy_0_9() -> None:
    # given a library whose overall figures pass but which is weak on one kind
    metrics = {"overall": GOOD["overall"], "by_kind": GOOD["by_kind"] | {"hand": {"balanced_accuracy": 0.88, "n_events": 30.0}}}
    # when the default gates check it, then the weak kind alone fails it
    assert gate_failures(metrics, GatesConfig()) == ["balanced accuracy on hand 0.88 < 0.9"]


@pytest.mark.parametrize(
    ("free", "phrases"),
    [
        ({"alarm_share_free_motion": 0.01, "false_alarms_per_min": 0.5}, []),
        ({"alarm_share_free_motion": 0.2, "false_alarms_per_min": 0.5}, ["specificity on free 0.8 < 0.9"]),
        ({"alarm_share_free_motion": 0.01, "false_alarms_per_min": 1.5}, ["false alarms per minute on free 1.5 > 1"]),
        ({"false_alarms_per_min": 0.5}, ["specificity on free could not be measured (gate >= 0.9)"]),
    ],
)
def test_a_kind_without_contact_is_held_to_its_specificity_and_false_alarms(free: dict, phrases: list[str]) -> None:
    # given free sweeps: no contact, so no balanced accuracy
    metrics = {"overall": GOOD["overall"], "by_kind": GOOD["by_kind"] | {"free": {"n_events": 0.0, **free}}}
    # then the kind gate reads the share of free motion the alarm stays off, and its false alarms
    assert gate_failures(metrics, GatesConfig()) == phrases


def test_winner_is_the_best_cv_score_ties_to_smaller_spread_then_faster_fit() -> None:
    assert choose_winner([score("a", 0.90), score("b", 0.95), score("c", 0.93)]).library == "b"
    assert choose_winner([score("a", 0.95, 0.02), score("b", 0.95, 0.01)]).library == "b"
    tied = [score("a", 0.95), score("b", 0.95)]
    assert choose_winner(tied, {"a": 10.0, "b": 2.0}).library == "b"
    assert choose_winner(tied).library == "a"


def test_only_eligible_libraries_can_win_unless_none_is() -> None:
    scores = [score("a", 0.90), score("b", 0.95), score("c", 0.93)]
    assert choose_winner(scores, eligible={"a", "c"}).library == "c"
    assert choose_winner(scores, eligible=set()).library == "b"
    assert choose_winner(scores, eligible=None).library == "b"


def test_the_default_rule_prefers_the_quicker_detector_among_those_that_pass_the_gates() -> None:
    # given three libraries: the best CV score is the slowest to warn out of fold, one fails the gates
    scores = [score("a", 0.996), score("b", 0.994), score("c", 0.999)]
    oof = {
        "a": {"latency_p95_ms": 101.0},
        "b": {"latency_p95_ms": 80.0},
        "c": {"latency_p95_ms": 40.0},
    }
    rule = EvaluateConfig().rank_by
    # then the quickest eligible one wins; the fastest ineligible one cannot
    assert choose_winner(scores, eligible={"a", "b"}, rank_by=rule, out_of_fold=oof).library == "b"
    # a tie in latency goes to the CV score, an unmeasured latency ranks last
    tied = oof | {"a": {"latency_p95_ms": 80.0}}
    assert choose_winner(scores, eligible={"a", "b"}, rank_by=rule, out_of_fold=tied).library == "a"
    assert choose_winner(scores, eligible={"a", "b"}, rank_by=rule, out_of_fold={"a": {"latency_p95_ms": 200.0}}).library == "a"
    # the paper's rule (rank_by [cv]) and a choice without eligible libraries read the CV score alone
    assert choose_winner(scores, eligible={"a", "b"}, rank_by=["cv"], out_of_fold=oof).library == "a"
    assert choose_winner(scores, eligible=set(), rank_by=rule, out_of_fold=oof).library == "c"
    assert choose_winner(scores, eligible=None, rank_by=rule, out_of_fold=oof).library == "c"


def test_the_rule_reads_the_out_of_fold_events_against_the_vision_labels() -> None:
    # given a model whose out-of-fold latency is 30 ms against the truth and 80 ms against the camera
    meta = {"cv": {"out_of_fold": GOOD["overall"] | {"latency_p95_ms": 30.0, "latency_p95_ms_vision": 80.0}}}
    # then the rule ranks it by what a lab has, and says so in the registry's reason
    figures = out_of_fold_figures(meta)
    assert figures["latency_p95_ms"] == 80.0
    reason = rule_reason(["latency_p95_ms", "cv"], score("a", 0.9941), figures)
    assert reason == (
        "the shortest out-of-fold p95 detection latency (80 ms against the vision labels), "
        "then the best cross-validated score (grouped 0.9941)"
    )
    assert out_of_fold_figures({"cv": {}}) == {}


def test_an_unknown_ranking_figure_is_refused_in_one_line() -> None:
    with pytest.raises(ContactguardError, match="evaluate.rank_by: unknown"):
        choose_winner([score("a", 0.9)], eligible={"a"}, rank_by=["accuracy"])
    with pytest.raises(ValidationError):
        EvaluateConfig(rank_by=["accuracy"])


def test_out_of_fold_gates_read_the_training_metadata() -> None:
    gates = GatesConfig()
    oof = GOOD["overall"] | {"by_kind": {"placement": {"balanced_accuracy": 0.95, "n_events": 60.0}}}
    assert cv_gate_failures({"cv": {"out_of_fold": oof}}, gates) == []
    noisy = oof | {"false_alarms_per_min": 3.5}
    assert cv_gate_failures({"cv": {"out_of_fold": noisy}}, gates) == ["false alarms per minute 3.5 > 1"]
    # the per-kind gate applies out of fold: the stylus session's kind fails on its own
    weak_probe = oof | {"by_kind": oof["by_kind"] | {"probe": {"balanced_accuracy": 0.85, "n_events": 17.0}}}
    assert cv_gate_failures({"cv": {"out_of_fold": weak_probe}}, gates) == ["balanced accuracy on probe 0.85 < 0.9"]
    # a model trained before out of fold was measured per kind cannot pass the per-kind gate
    (failure,) = cv_gate_failures({"cv": {"out_of_fold": GOOD["overall"]}}, gates)
    assert "per kind not measured" in failure
    assert cv_gate_failures({"cv": {"out_of_fold": GOOD["overall"]}}, GatesConfig(min_kind_balanced_accuracy=None)) == []
    # a model trained on subsampled rows has no out-of-fold events: not a pass
    for meta in ({"cv": {"out_of_fold": None}}, {"cv": {}}, {}):
        (failure,) = cv_gate_failures(meta, gates)
        assert "not measured" in failure and "oof_max_rows" in failure


def test_out_of_fold_gates_read_the_events_against_the_vision_labels() -> None:
    # given out-of-fold figures whose ground-truth events pass but whose vision-label events do not
    gates = GatesConfig()
    oof = GOOD["overall"] | {
        "false_alarms_per_min_vision": 1.8, "events_vs_ground_truth": 1,
        "by_kind": {"placement": {"balanced_accuracy": 0.95, "n_events": 60.0, "missed_share_vision": 0.05}},
    }
    # then the choice reads what a lab has (the vision labels): the truth only measures it
    assert cv_gate_failures({"cv": {"out_of_fold": oof}}, gates) == ["false alarms per minute 1.8 > 1"]
    assert cv_gate_failures({"cv": {"out_of_fold": oof | {"false_alarms_per_min_vision": 0.4}}}, gates) == []


def test_reports_selecting_by_different_scores_are_refused() -> None:
    with pytest.raises(ContactguardError, match="different scores"):
        choose_winner([score("a", 0.9), CvScore("b", "kfold", 0.99, 0.0, {})])


def test_tune_report_is_read_at_chosen_select_by_mean(tmp_path: Path) -> None:
    p = tmp_path / "xgboost.json"
    p.write_text(json.dumps({"select_by": "grouped", "chosen": {"grouped": {"mean": 0.91, "std": 0.02}, "kfold": {"mean": 0.99}}}))
    s = read_cv_score(p, "xgboost")
    assert (s.mean, s.std, s.select_by) == (0.91, 0.02, "grouped")


@pytest.mark.parametrize(
    ("content", "phrase"),
    [(None, "not found; tune xgboost first"), ("{", "not valid JSON"), ('{"select_by": "grouped", "chosen": {}}', "chosen[select_by]")],
)
def test_a_bad_tune_report_is_one_line_naming_the_file(tmp_path: Path, content: str | None, phrase: str) -> None:
    p = tmp_path / "xgboost.json"
    if content is not None:
        p.write_text(content)
    with pytest.raises(ContactguardError) as err:
        read_cv_score(p, "xgboost")
    assert str(p) in str(err.value) and phrase in str(err.value) and "\n" not in str(err.value)
