"""95 % intervals of the headline figures: closed forms where they exist, a
seeded bootstrap where not, and what a trace with known misses and false
alarms gives."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from contactguard.decision import Thresholds
from contactguard.evaluation.config import EvaluateConfig, EventsConfig, IntervalsConfig
from contactguard.evaluation.evaluate import SessionTrace, evaluate_traces, out_of_fold_metrics, session_kind
from contactguard.evaluation.intervals import (
    bootstrap_balanced_accuracy,
    bootstrap_percentile,
    confusion_counts,
    event_intervals,
    flat_bounds,
    poisson_rate,
    wilson,
    with_interval,
)
from contactguard.evaluation.metrics import pool, stream_events
from contactguard.evaluation.publish import numeric_metrics

CFG = IntervalsConfig()
RATE_HZ = 100


def test_wilson_of_no_miss_in_150_events_is_zero_to_about_2_5_percent() -> None:
    lo, hi = wilson(0, 150)
    assert lo == 0.0 and hi == pytest.approx(0.0250, abs=2e-4)
    # the 2 % gate cannot be shown with fewer events than that: 0 of 100 still allows 3.7 %
    assert wilson(0, 100)[1] > 0.02


def test_wilson_agrees_with_scipy_and_stays_inside_0_1() -> None:
    for k, n in ((0, 7), (3, 13), (11, 67), (67, 67)):
        ci = stats.binomtest(k, n).proportion_ci(method="wilson")
        assert wilson(k, n) == pytest.approx([ci.low, ci.high], abs=1e-12)
        assert 0.0 <= wilson(k, n)[0] <= k / n <= wilson(k, n)[1] <= 1.0


def test_poisson_interval_of_no_false_alarm_in_20_minutes() -> None:
    # Garwood: 0 events -> upper bound -ln(0.025) = 3.689 events
    lo, hi = poisson_rate(0, 20.0)
    assert lo == 0.0 and hi == pytest.approx(3.689 / 20, abs=1e-3)


def test_poisson_interval_of_21_false_alarms_in_8_5_minutes_holds_the_rate() -> None:
    lo, hi = poisson_rate(21, 8.5)
    assert lo == pytest.approx(12.998 / 8.5, abs=1e-3) and hi == pytest.approx(32.102 / 8.5, abs=1e-3)
    assert lo < 21 / 8.5 < hi


def test_bad_counts_are_refused() -> None:
    with pytest.raises(ValueError):
        wilson(3, 0)
    with pytest.raises(ValueError):
        poisson_rate(1, 0.0)


def test_bootstrap_is_the_same_for_a_seed_and_holds_the_point_estimate() -> None:
    latencies = np.random.default_rng(5).gamma(2.0, 15.0, size=150)
    a = bootstrap_percentile(latencies, 95, CFG)
    assert a == bootstrap_percentile(latencies, 95, IntervalsConfig(seed=CFG.seed))
    assert a is not None and a[0] <= np.percentile(latencies, 95) <= a[1]
    other = bootstrap_percentile(latencies, 95, IntervalsConfig(seed=CFG.seed + 1))
    assert other != a  # the seed is what makes it repeatable, not a constant answer
    median = bootstrap_percentile(latencies, 50, CFG)
    assert median is not None and median[0] <= np.median(latencies) <= median[1]
    assert bootstrap_percentile([12.0], 50, CFG) is None  # one event: nothing to resample


def test_balanced_accuracy_bootstrap_resamples_sessions() -> None:
    # given four sessions, one of them much worse
    y = np.r_[np.ones(50), np.zeros(50)].astype(int)
    good = confusion_counts(y, y)
    bad = confusion_counts(y, np.r_[np.zeros(30), np.ones(20), np.zeros(50)])
    counts = np.array([good, good, good, bad])
    lo, hi = bootstrap_balanced_accuracy(counts, CFG)
    pooled = (180 / 200 + 1.0) / 2
    # then the interval holds the pooled figure and reaches down to the bad session's pull
    assert lo < pooled < hi == 1.0 and lo <= 0.86
    assert bootstrap_balanced_accuracy(counts[:1], CFG) is None


def _trace(truth: np.ndarray, decision: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t_ns = (np.arange(len(truth)) * 1e9 / RATE_HZ).astype(np.int64)
    return truth.astype(np.int8), decision.astype(np.int8), t_ns


def known_trace(n_contacts: int = 20, n_missed: int = 2, n_false: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """10 s blocks: a 1 s contact at 2 s, the alarm on 50 ms after it except for
    the missed ones; the false alarms 0.3 s long at 7 s, in free motion."""
    block = 10 * RATE_HZ
    truth = np.zeros(n_contacts * block)
    alarm = np.zeros_like(truth)
    for i in range(n_contacts):
        c = i * block + 2 * RATE_HZ
        truth[c : c + RATE_HZ] = 1
        if i >= n_missed:
            alarm[c + 5 : c + RATE_HZ + 5] = 1
        if i < n_false:
            alarm[i * block + 7 * RATE_HZ : i * block + 7 * RATE_HZ + 30] = 1
    return _trace(truth, alarm)


def test_a_trace_with_known_misses_and_false_alarms_gives_their_counts_and_intervals() -> None:
    # given 20 contacts, 2 of them missed, 3 false alarms over 20 x 9 s of free motion
    truth, alarm, t_ns = known_trace()
    streams = [stream_events(truth, alarm, t_ns, EventsConfig())]
    # when
    out = pool(streams) | event_intervals(streams, CFG)
    # then
    assert (out["n_events"], out["n_missed"], out["n_false_alarms"]) == (20, 2, 3)
    assert out["free_motion_min"] == pytest.approx(3.0)
    assert out["missed_share"] == 0.1 and out["detected_share"] == 0.9
    assert out["missed_share_ci95"] == pytest.approx(wilson(2, 20)) and out["missed_share_ci95"][0] > 0.02
    assert out["detected_share_ci95"] == pytest.approx([1 - out["missed_share_ci95"][1], 1 - out["missed_share_ci95"][0]])
    assert out["false_alarms_per_min"] == pytest.approx(1.0)
    assert out["false_alarms_per_min_ci95"] == pytest.approx(poisson_rate(3, 3.0))
    # every detected contact 50 ms late: the bootstrap cannot widen a constant
    assert out["latency_p95_ms"] == 50.0 and out["latency_p95_ms_ci95"] == [50.0, 50.0]


def test_a_block_without_events_or_free_motion_has_no_made_up_interval() -> None:
    truth, alarm, t_ns = _trace(np.zeros(500), np.zeros(500))
    out = event_intervals([stream_events(truth, alarm, t_ns, EventsConfig())], CFG)
    assert "missed_share_ci95" not in out and "latency_p95_ms_ci95" not in out
    assert out["false_alarms_per_min_ci95"][0] == 0.0


def _session(sid: str, kind: str, truth: np.ndarray, vision: np.ndarray, p: np.ndarray, gt: bool = True) -> SessionTrace:
    t_ns = (np.arange(len(truth)) * 1e9 / RATE_HZ).astype(np.int64)
    decision = (p >= 0.5).astype(np.int8)
    return SessionTrace(sid, kind, t_ns, p, decision, vision.astype(np.int8), truth.astype(np.int8) if gt else None)


def test_event_figures_are_against_ground_truth_with_the_vision_ones_beside_them() -> None:
    # given sessions whose camera label starts 40 ms (4 samples) after the true contact
    # and a detector that fires exactly at the true onset
    truth, alarm, _ = known_trace(n_contacts=6, n_missed=0, n_false=0)
    vision = np.roll(truth, 4)
    traces = [_session(f"s{i}", "abs", truth, vision, alarm.astype(float)) for i in range(3)]
    # when
    m = evaluate_traces("lib", Thresholds(on=0.5, off=0.5, min_hold_s=0.0), traces, EvaluateConfig()).metrics
    # then the headline latency is against the truth, the one against the late vision label 40 ms shorter
    o = m["overall"]
    assert o["events_vs_ground_truth"] == 1.0
    assert o["latency_median_ms"] == pytest.approx(50.0) and o["latency_median_ms_vision"] == pytest.approx(10.0)
    assert o["n_events"] == o["n_events_vision"] == 18 and o["missed_share_ci95"] == pytest.approx(wilson(0, 18))
    assert "latency_p95_ms_ci95_vision" in o and "balanced_accuracy_ci95" in o  # three sessions: resampled
    assert m["ground_truth"]["overall"]["latency_median_ms"] == o["latency_median_ms"]


def test_out_of_fold_is_measured_per_kind_of_offline_session() -> None:
    # given two obstacle placements, the stylus session and free sweeps (no contact)
    truth, alarm, t_ns = known_trace(n_contacts=4, n_missed=0, n_false=1)
    n = len(truth)
    placements = np.repeat(["p0", "p1", "probe0", "free0"], n)
    sessions = np.repeat(["a", "b", "c", "d"], n)
    gt = np.r_[truth, truth, truth, np.zeros(n)]
    p = np.r_[alarm, alarm, alarm, np.zeros(n)].astype(float)
    p[3 * n + 300 : 3 * n + 330] = 0.9  # one blip in the free sweeps
    t = np.tile(t_ns, 4)
    # when
    oof = out_of_fold_metrics(sessions, t, gt, p, Thresholds(on=0.5, off=0.5, min_hold_s=0.0), EvaluateConfig(), gt, placements)
    # then
    assert oof is not None and set(oof["by_kind"]) == {"placement", "probe", "free"}
    free = oof["by_kind"]["free"]
    assert free["n_events"] == 0 and "balanced_accuracy" not in free and free["n_false_alarms"] == 1
    assert oof["by_kind"]["placement"]["n_sessions"] == 2 and "balanced_accuracy_ci95" in oof["by_kind"]["placement"]
    assert oof["n_false_alarms"] == 4 and oof["false_alarms_per_min_ci95"] == pytest.approx(
        poisson_rate(4, oof["free_motion_min"])
    )


@pytest.mark.parametrize(
    ("placement_id", "kind"), [("p0", "placement"), ("p12", "placement"), ("probe0", "probe"), ("free0", "free"), ("u-hand", "u-hand")]
)
def test_the_kind_of_an_offline_session_comes_from_its_placement_id(placement_id: str, kind: str) -> None:
    assert session_kind(placement_id) == kind


def test_a_headline_figure_reads_value_and_interval_and_mlflow_gets_the_bounds() -> None:
    block = {"missed_share": 0.0, "missed_share_ci95": [0.0, 0.025], "n_events": 150.0}
    assert with_interval(block, "missed_share", ".3g") == "0 [0, 0.025]"
    assert with_interval(block, "n_events", ".0f") == "150" and with_interval(block, "latency_p95_ms") is None
    assert flat_bounds(block, ["missed_share", "latency_p95_ms"], "oof_") == {
        "oof_missed_share_ci95_lo": 0.0,
        "oof_missed_share_ci95_hi": 0.025,
    }
    assert numeric_metrics({"overall": block}) == {
        "overall.missed_share": 0.0,
        "overall.missed_share_ci95_lo": 0.0,
        "overall.missed_share_ci95_hi": 0.025,
        "overall.n_events": 150.0,
    }
