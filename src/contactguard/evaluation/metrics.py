"""Sample-level and event-level metrics of a collision detector.

Sample level is what the paper reports: how often the classifier agrees with
the reference label, sample by sample. Event level is what a surgeon lives
with: a contact is a run of collision labels; it is detected when the
hysteresis decision switches on near it; an alarm that belongs to no contact
is a false alarm.

Everything here is pure: arrays in, plain dicts of floats out. Times are int64
nanoseconds of one continuous stream (one session), sorted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from contactguard.evaluation.config import EventsConfig


@dataclass(frozen=True)
class Event:
    """One contact (or one alarm): first and last positive sample times, in ns."""

    start_ns: int
    end_ns: int


def sample_period_ns(t_ns: np.ndarray) -> float:
    """The stream's typical sample period (median spacing), in ns; 0 for fewer than 2 samples."""
    if len(t_ns) < 2:
        return 0.0
    return float(np.median(np.diff(np.asarray(t_ns, dtype=np.int64))))


def runs(flags: np.ndarray, t_ns: np.ndarray) -> list[Event]:
    """Maximal runs of consecutive true samples, as (first, last) sample times."""
    f = np.asarray(flags).astype(bool)
    if not f.any():
        return []
    padded = np.concatenate(([False], f, [False]))
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    starts, stops = edges[0::2], edges[1::2] - 1
    t = np.asarray(t_ns, dtype=np.int64)
    return [Event(int(t[a]), int(t[b])) for a, b in zip(starts, stops, strict=True)]


def contact_events(labels: np.ndarray, t_ns: np.ndarray, cfg: EventsConfig) -> list[Event]:
    """Contacts in a label stream: runs of 1, merged across gaps shorter than
    ``cfg.merge_gap_s``, dropped when shorter than ``cfg.min_duration_s``.

    The duration of a run counts its last sample's period, so a single-sample
    contact lasts one sample period.
    """
    period = sample_period_ns(t_ns)
    merged: list[Event] = []
    gap_ns = cfg.merge_gap_s * 1e9
    for ev in runs(labels, t_ns):
        if merged and ev.start_ns - merged[-1].end_ns - period <= gap_ns:
            merged[-1] = Event(merged[-1].start_ns, ev.end_ns)
        else:
            merged.append(ev)
    min_ns = cfg.min_duration_s * 1e9
    return [ev for ev in merged if ev.end_ns - ev.start_ns + period >= min_ns]


@dataclass(frozen=True)
class StreamEvents:
    """Event-level outcome of one stream; pooled across sessions by :func:`pool`."""

    latencies_ms: list[float]  # one per detected contact; negative: the alarm came before the label
    n_events: int
    n_missed: int
    n_alarms: int
    n_false_alarms: int
    free_motion_s: float  # time with no contact label, the denominator of false alarms per minute
    # with a force reading: the contact force at each detected contact's first alarm sample, N
    detection_force_n: tuple[float, ...] = ()


def stream_events(
    labels: np.ndarray, decision: np.ndarray, t_ns: np.ndarray, cfg: EventsConfig, force_n: np.ndarray | None = None
) -> StreamEvents:
    """Match the decision's alarms with the label's contacts in one stream.

    A contact [start, end] is detected when the decision is on at some sample
    within [start - tol, end + tol]; its latency is that first sample's time
    minus ``start``. An alarm (a run of decision on) that overlaps no
    contact's widened interval is a false alarm. With ``force_n`` (the
    recording's force at each sample), the force at that first alarm sample
    too: the push the operator had made when the alarm sounded.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    d = np.asarray(decision).astype(bool)
    events = contact_events(labels, t, cfg)
    tol = int(cfg.match_tolerance_s * 1e9)
    latencies: list[float] = []
    forces: list[float] = []
    missed = 0
    for ev in events:
        lo = np.searchsorted(t, ev.start_ns - tol, side="left")
        hi = np.searchsorted(t, ev.end_ns + tol, side="right")
        on = np.flatnonzero(d[lo:hi])
        if on.size == 0:
            missed += 1
        else:
            latencies.append((int(t[lo + on[0]]) - ev.start_ns) / 1e6)
            if force_n is not None and np.isfinite(force_n[lo + on[0]]):
                forces.append(float(force_n[lo + on[0]]))
    alarms = runs(d, t)
    false_alarms = sum(
        1
        for a in alarms
        if not any(a.start_ns <= ev.end_ns + tol and a.end_ns >= ev.start_ns - tol for ev in events)
    )
    free_s = float(np.count_nonzero(np.asarray(labels) == 0)) * sample_period_ns(t) / 1e9
    return StreamEvents(latencies, len(events), missed, len(alarms), false_alarms, free_s, tuple(forces))


def pool(streams: list[StreamEvents]) -> dict[str, float]:
    """Event metrics over several streams: latency median and p95 (ms), missed share,
    false alarms per minute of free motion. A figure that cannot be measured
    (no contact, no detection, no free motion) is left out rather than invented."""
    lat = [x for s in streams for x in s.latencies_ms]
    n_events = sum(s.n_events for s in streams)
    n_missed = sum(s.n_missed for s in streams)
    n_false = sum(s.n_false_alarms for s in streams)
    free_s = sum(s.free_motion_s for s in streams)
    out: dict[str, float] = {
        "n_events": float(n_events),
        "n_missed": float(n_missed),
        "n_false_alarms": float(n_false),
        "free_motion_min": free_s / 60.0,
    }
    if n_events:
        out["missed_share"] = n_missed / n_events
        out["detected_share"] = 1.0 - n_missed / n_events
    if lat:
        out["latency_median_ms"] = float(np.median(lat))
        out["latency_p95_ms"] = float(np.percentile(lat, 95))
    forces = [x for s in streams for x in s.detection_force_n]
    if forces:
        out["detection_force_median_n"] = float(np.median(forces))
        out["detection_force_p90_n"] = float(np.percentile(forces, 90))
    if free_s > 0:
        out["false_alarms_per_min"] = n_false / (free_s / 60.0)
    return out


# what :func:`pool` (and its intervals) measure; the rest of a block is sample level
EVENT_FIGURES = (
    "n_events",
    "n_missed",
    "n_false_alarms",
    "free_motion_min",
    "missed_share",
    "detected_share",
    "latency_median_ms",
    "latency_p95_ms",
    "false_alarms_per_min",
    "detection_force_median_n",
    "detection_force_p90_n",
)
VISION_SUFFIX = "_vision"


def is_event_key(key: str) -> bool:
    """An event figure or its interval (``<figure>_ci95``)."""
    return key in EVENT_FIGURES or key.removesuffix("_ci95") in EVENT_FIGURES


def headline_events(vision: dict[str, Any], truth: dict[str, Any] | None) -> dict[str, Any]:
    """One block whose event figures are against ground truth where ``truth``
    covers the same sessions, else against the vision labels
    (``events_vs_ground_truth`` 1 or 0), and whose vision-label event figures
    are kept beside them with the suffix ``_vision``. Sample-level figures stay
    against the vision labels (the paper's reference)."""
    out = {k: v for k, v in vision.items() if not is_event_key(k)}
    out |= {k + VISION_SUFFIX: v for k, v in vision.items() if is_event_key(k)}
    use_truth = truth is not None and truth.get("n_sessions") == vision.get("n_sessions")
    source = truth if use_truth and truth is not None else vision
    out |= {k: v for k, v in source.items() if is_event_key(k)}
    out["events_vs_ground_truth"] = 1.0 if use_truth else 0.0
    return out


def sample_metrics(y_true: np.ndarray, p: np.ndarray, threshold: float = 0.5) -> dict[str, float]:
    """Accuracy, balanced accuracy, F1 (at ``threshold``), ROC-AUC, PR-AUC and Brier score.

    Samples whose probability is NaN are left out (``n_nan``). Figures that
    need both classes (balanced accuracy, ROC-AUC, PR-AUC) are left out when
    the reference holds only one.
    """
    from sklearn.metrics import (
        accuracy_score,
        average_precision_score,
        balanced_accuracy_score,
        brier_score_loss,
        f1_score,
        roc_auc_score,
    )

    y = np.asarray(y_true).astype(int)
    prob = np.asarray(p, dtype=float)
    ok = np.isfinite(prob)
    out: dict[str, float] = {"n_samples": float(len(y)), "n_nan": float(np.count_nonzero(~ok))}
    y, prob = y[ok], prob[ok]
    if len(y) == 0:
        return out
    pred = (prob >= threshold).astype(int)
    out["positive_share"] = float(y.mean())
    out["accuracy"] = float(accuracy_score(y, pred))
    out["f1"] = float(f1_score(y, pred, zero_division=0.0))
    out["brier"] = float(brier_score_loss(y, prob, pos_label=1))
    if y.min() != y.max():
        out["balanced_accuracy"] = float(balanced_accuracy_score(y, pred))
        out["roc_auc"] = float(roc_auc_score(y, prob))
        out["pr_auc"] = float(average_precision_score(y, prob))
    return out


def decision_metrics(y_true: np.ndarray, decision: np.ndarray) -> dict[str, float]:
    """Sample-level agreement of the hysteresis decision (what the operator hears)."""
    from sklearn.metrics import balanced_accuracy_score

    y = np.asarray(y_true).astype(int)
    d = np.asarray(decision).astype(int)
    if len(y) == 0:
        return {}
    out = {"decision_accuracy": float(np.mean(y == d))}
    if (y == 0).any():
        # an alarm that never stops has no false alarm *onsets*; this catches it
        out["alarm_share_free_motion"] = float(d[y == 0].mean())
    if y.min() != y.max():
        out["decision_balanced_accuracy"] = float(balanced_accuracy_score(y, d))
    return out
