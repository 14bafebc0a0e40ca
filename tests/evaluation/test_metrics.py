"""Event metrics on hand-made streams with known latencies, misses and false
alarms; sample metrics that stay defined (and silent) on one-class data."""

from __future__ import annotations

import numpy as np
import pytest

from contactguard.decision import Thresholds
from contactguard.evaluation.config import EvaluateConfig, EventsConfig
from contactguard.evaluation.evaluate import evaluate_model
from contactguard.evaluation.metrics import contact_events, decision_metrics, pool, sample_metrics, stream_events

PERIOD_NS = 10_000_000  # 100 Hz


def stream(duration_s: float = 10.0) -> np.ndarray:
    return np.arange(int(duration_s * 100), dtype=np.int64) * PERIOD_NS


def on(t_ns: np.ndarray, *spans: tuple[float, float]) -> np.ndarray:
    """int8 flags, 1 on each [a, b) span in seconds."""
    out = np.zeros(len(t_ns), dtype=np.int8)
    for a, b in spans:
        out[(t_ns >= a * 1e9 - 1) & (t_ns < b * 1e9 - 1)] = 1
    return out


CFG = EventsConfig(merge_gap_s=0.2, min_duration_s=0.1, match_tolerance_s=0.5)


def test_contacts_merge_across_short_gaps_and_drop_blips() -> None:
    t = stream()
    # given: a contact with a 0.1 s flicker inside, a 0.05 s blip, and a contact 0.5 s later
    label = on(t, (1.0, 2.0), (2.1, 3.0), (5.0, 5.05), (3.5, 4.0))
    # when
    events = contact_events(label, t, CFG)
    # then: the flicker is one contact, the blip is none, the later one stands alone
    assert [(e.start_ns / 1e9, round(e.end_ns / 1e9, 2)) for e in events] == [(1.0, 2.99), (3.5, 3.99)]


def test_latency_miss_and_false_alarm_are_counted_as_a_surgeon_would() -> None:
    t = stream()
    label = on(t, (1.0, 2.0), (4.0, 4.5))
    # detected 120 ms late; the second contact never; a lone alarm at 7 s
    decision = on(t, (1.12, 2.1), (7.0, 7.3))
    s = stream_events(label, decision, t, CFG)
    assert s.latencies_ms == pytest.approx([120.0])
    assert (s.n_events, s.n_missed, s.n_alarms, s.n_false_alarms) == (2, 1, 2, 1)
    assert s.free_motion_s == pytest.approx((1000 - 150) * 0.01)
    pooled = pool([s])
    assert pooled["missed_share"] == pytest.approx(0.5)
    assert pooled["false_alarms_per_min"] == pytest.approx(1 / (8.5 / 60))
    assert pooled["latency_median_ms"] == pytest.approx(120.0)


def test_alarm_just_before_the_camera_label_is_an_early_detection_not_a_false_alarm() -> None:
    t = stream()
    label = on(t, (3.0, 4.0))
    decision = on(t, (2.8, 4.0))  # the strain rose before the camera saw the contact
    s = stream_events(label, decision, t, CFG)
    assert s.latencies_ms == pytest.approx([-200.0])
    assert s.n_false_alarms == 0


def test_alarm_far_from_any_contact_is_false_even_when_it_outlasts_the_tolerance() -> None:
    t = stream()
    label = on(t, (3.0, 4.0))
    decision = on(t, (5.0, 6.0))  # starts 1 s after the contact ended, tolerance 0.5 s
    s = stream_events(label, decision, t, CFG)
    assert (s.n_missed, s.n_false_alarms) == (1, 1)


def test_pool_over_sessions_gives_median_and_p95_of_all_latencies() -> None:
    t = stream(30.0)
    label = on(t, *[(2.0 * i + 1, 2.0 * i + 2) for i in range(10)])
    delays = [0.01 * (i + 1) for i in range(10)]  # 10 ... 100 ms
    decision = on(t, *[(2.0 * i + 1 + d, 2.0 * i + 2) for i, d in enumerate(delays)])
    out = pool([stream_events(label, decision, t, CFG)])
    assert out["latency_median_ms"] == pytest.approx(55.0)
    assert out["latency_p95_ms"] == pytest.approx(np.percentile(np.arange(10, 101, 10), 95))
    assert out["missed_share"] == 0.0
    assert out["n_false_alarms"] == 0.0


def test_the_force_at_each_alarm_is_what_the_operator_had_pushed_when_it_sounded() -> None:
    t = stream(30.0)
    starts = [2.0 * i + 1 for i in range(10)]
    label = on(t, *[(a, a + 1) for a in starts])
    # each contact's force ramps at 1 N/s from its start; detected 10 ... 100 ms late; one never
    force = np.zeros(len(t))
    for a in starts:
        inside = (t >= a * 1e9 - 1) & (t < (a + 1) * 1e9 - 1)
        force[inside] = (t[inside] - a * 1e9) / 1e9
    delays = [0.01 * (i + 1) for i in range(9)]
    decision = on(t, *[(a + d, a + 1) for a, d in zip(starts, delays, strict=False)])
    s = stream_events(label, decision, t, CFG, force)
    assert s.detection_force_n == pytest.approx(delays)
    out = pool([s])
    assert out["detection_force_median_n"] == pytest.approx(0.05)
    assert out["detection_force_p90_n"] == pytest.approx(np.percentile(delays, 90))
    # no force recorded: no figure rather than a made-up one
    assert "detection_force_median_n" not in pool([stream_events(label, decision, t, CFG)])


def test_no_contact_means_no_latency_or_missed_share_rather_than_a_made_up_number() -> None:
    t = stream()
    out = pool([stream_events(np.zeros(len(t), np.int8), np.zeros(len(t), np.int8), t, CFG)])
    assert "latency_median_ms" not in out and "missed_share" not in out
    assert out["false_alarms_per_min"] == 0.0


def test_sample_metrics_perfect_and_inverted() -> None:
    y = np.array([0, 0, 1, 1, 0, 1])
    good = sample_metrics(y, y * 0.9 + 0.05)
    assert good["accuracy"] == good["balanced_accuracy"] == good["f1"] == good["roc_auc"] == 1.0
    assert good["brier"] == pytest.approx(0.05**2)
    bad = sample_metrics(y, 1 - (y * 0.9 + 0.05))
    assert bad["balanced_accuracy"] == 0.0 and bad["roc_auc"] == 0.0


def test_sample_metrics_on_one_class_leave_out_what_is_undefined() -> None:
    out = sample_metrics(np.zeros(50, int), np.full(50, 0.2))
    assert out["accuracy"] == 1.0
    assert "balanced_accuracy" not in out and "roc_auc" not in out and "pr_auc" not in out


def test_nan_probabilities_are_counted_and_left_out() -> None:
    out = sample_metrics(np.array([0, 1, 1, 0]), np.array([0.1, np.nan, 0.9, 0.2]))
    assert out["n_nan"] == 1.0 and out["accuracy"] == 1.0


def test_event_latency_uses_the_models_hysteresis_thresholds() -> None:
    import pandas as pd

    # given: one session whose probability ramps up during a contact starting at 2 s
    t = stream()
    label = on(t, (2.0, 5.0))
    p = np.where(label == 1, np.clip((t - 2e9) / 1e9, 0, 1), 0.0)  # P = seconds since onset
    table = pd.DataFrame(
        {"session_id": "s", "material": "abs", "t_ns": t, "label": label, "gt_contact": -1, "p": p}
    )
    cfg = EvaluateConfig()
    for on_at in (0.3, 0.7):
        th = Thresholds(on=on_at, off=0.1, min_hold_s=0.0)
        ev = evaluate_model(table, "x", lambda rows: rows["p"].to_numpy(), th, cfg)
        # then: the alarm sounds when P crosses the model's own "on" threshold
        assert ev.metrics["overall"]["latency_median_ms"] == pytest.approx(on_at * 1000, abs=10)
    assert "ground_truth" not in ev.metrics


def test_an_alarm_that_never_stops_has_no_false_alarm_onsets_but_is_caught() -> None:
    t = stream()
    label = on(t, (3.0, 4.0))
    always = np.ones(len(t), np.int8)
    s = stream_events(label, always, t, CFG)
    assert s.n_false_alarms == 0 and s.n_missed == 0  # event figures alone would call it perfect
    out = decision_metrics(label, always)
    assert out["alarm_share_free_motion"] == 1.0 and out["decision_balanced_accuracy"] == 0.5
