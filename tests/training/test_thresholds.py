"""The thresholds a model ships with: the most sensitive "on" whose
out-of-fold false alarms stay within the operator's budget."""

from __future__ import annotations

import numpy as np

from contactguard.evaluation.config import EventsConfig
from contactguard.learners.config import ModelConfig
from contactguard.training.thresholds import choose, pick, score_candidates

RATE_NS = 10_000_000  # 100 Hz


def _session(contacts: list[tuple[float, float, float]], blips: list[tuple[float, float]], duration_s: float = 60.0):
    """Vision labels with ``contacts`` (start s, end s, probability inside) and
    free-motion ``blips`` (time s, probability for 0.3 s): what a model scores."""
    t = np.arange(int(duration_s * 1e9 / RATE_NS)) * RATE_NS
    label = np.zeros(t.size, np.int8)
    p = np.full(t.size, 0.05)
    for start, end, height in contacts:
        inside = (t >= start * 1e9) & (t < end * 1e9)
        label[inside] = 1
        p[inside] = height
    for at, height in blips:
        p[(t >= at * 1e9) & (t < (at + 0.3) * 1e9)] = height
    return t, label, p


def _config(budget: float) -> ModelConfig:
    return ModelConfig(libraries=["lightgbm"], n_threads=1, threshold_max_false_alarms_per_min=budget)


def test_the_lowest_on_within_the_false_alarm_budget_is_chosen() -> None:
    # given contacts scored 0.9 and free-motion blips of 0.5 and 0.7 in one minute
    t, y, p = _session([(5, 7, 0.9), (20, 22, 0.9), (40, 42, 0.9)], [(12, 0.5), (30, 0.7)])
    sessions = np.zeros(t.size, int)
    scored = {c.thresholds.on: c for c in score_candidates(sessions, t, y, p, EventsConfig(), gap=0.2)}
    # then "on" 0.5 raises both blips, 0.55 one, 0.75 none, and none misses a contact
    assert scored[0.5].false_alarms_per_min > scored[0.55].false_alarms_per_min > scored[0.75].false_alarms_per_min == 0
    assert all(c.missed_share == 0 for c in scored.values() if c.thresholds.on <= 0.85)
    # when the budget allows no alarm in the minute, the most sensitive quiet "on" is 0.7+: 0.75
    assert choose(_config(0.5), EventsConfig(), y, p, sessions, t).on == 0.75
    # and a budget of one alarm a minute lets 0.55 through (one blip, in ~0.9 min of free motion: > 1/min)
    assert choose(_config(1.2), EventsConfig(), y, p, sessions, t).on == 0.55


def test_with_no_candidate_within_budget_the_fewest_false_alarms_win() -> None:
    # given blips as high as the contacts: every "on" that detects raises them
    t, y, p = _session([(5, 7, 0.9)], [(12, 0.99), (30, 0.99)])
    sessions = np.zeros(t.size, int)
    scored = score_candidates(sessions, t, y, p, EventsConfig(), gap=0.2)
    assert min(c.false_alarms_per_min for c in scored) > 0.5
    chosen = pick(scored, 0.5)
    assert chosen.on == min(c.thresholds.on for c in scored if c.false_alarms_per_min == min(x.false_alarms_per_min for x in scored))


def test_without_whole_sessions_the_roc_rule_is_used() -> None:
    t, y, p = _session([(5, 7, 0.9)], [(12, 0.5)])
    # no session or time columns (subsampled rows): the sample ROC's Youden rule
    th = choose(_config(0.5), EventsConfig(), y, p, None, None)
    assert th.on == 0.6  # Youden's J is flat and 0.6 (the preferred "on") is within its tolerance


def test_the_budget_holds_in_every_kind_of_session_not_only_on_average() -> None:
    # given a long placement session that is quiet, and a short free-sweep session with one 0.6 blip
    t1, y1, p1 = _session([(5, 7, 0.9), (20, 22, 0.9)], [], duration_s=600.0)
    t2, y2, p2 = _session([], [(30, 0.6)], duration_s=60.0)
    t = np.concatenate([t1, t2])
    y, p = np.concatenate([y1, y2]), np.concatenate([p1, p2])
    sessions = np.repeat(["p0", "free0"], [t1.size, t2.size])
    # pooled, "on" 0.5 raises one false alarm in ~11 minutes of free motion: within 0.5 a minute
    (pooled,) = [c for c in score_candidates(sessions, t, y, p, EventsConfig(), gap=0.2) if c.thresholds.on == 0.5]
    assert pooled.false_alarms_per_min < 0.5
    # when the sessions' kinds are known, the free sweeps alone raise 1 a minute: "on" must clear the blip
    th = choose(_config(0.5), EventsConfig(), y, p, sessions, t, placements=sessions)
    assert th.on == 0.65
