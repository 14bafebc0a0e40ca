"""The hysteresis thresholds a model ships with, chosen from its out-of-fold
(grouped) probabilities on the offline sessions, against the vision labels
(what a lab has; the simulator's ground truth never chooses anything).

Two rules (``model.threshold_rule``):

``events`` (default)
    The most sensitive ``on`` whose out-of-fold false alarms in free motion stay
    within ``model.threshold_max_false_alarms_per_min`` in every kind of offline
    session (obstacle placements, stylus, free sweeps: as the gates read them,
    so a detector quiet on average but not in free sweeps is not quiet): the
    operator's budget of false alarms decides, and within it the detector is as quick and misses
    as little as it can (a lower ``on`` switches earlier and never misses more).
    When no candidate is within budget, the one with the fewest false alarms
    (the lower ``on`` of a tie). ``off`` = ``on - threshold_gap``.
``roc``
    :func:`contactguard.decision.choose_thresholds` (Youden's J on the sample ROC).

The events rule scores a threshold by the alarms it raises, which the sample
ROC cannot see: a 0.25 s blip in free motion costs as much as a long one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contactguard.decision import Thresholds, apply_hysteresis, choose_thresholds
from contactguard.evaluation.config import EventsConfig
from contactguard.evaluation.evaluate import session_kind
from contactguard.evaluation.metrics import StreamEvents, pool, stream_events
from contactguard.learners.config import ModelConfig

# the "on" values tried: wide enough that one lucky split cannot make the
# detector trigger-happy (below 0.3) or deaf (above 0.95)
CANDIDATES = tuple(round(x, 2) for x in np.arange(0.30, 0.951, 0.05))


@dataclass(frozen=True)
class Candidate:
    """One ``on`` threshold and its out-of-fold event figures: pooled, and the
    worst kind of session's false alarms per minute."""

    thresholds: Thresholds
    false_alarms_per_min: float
    missed_share: float
    worst_kind_false_alarms_per_min: float


def score_candidates(
    sessions: np.ndarray,
    t_ns: np.ndarray,
    label: np.ndarray,
    probability: np.ndarray,
    events: EventsConfig,
    gap: float,
    min_hold_s: float = Thresholds.min_hold_s,
    candidates: tuple[float, ...] = CANDIDATES,
    placements: np.ndarray | None = None,
) -> list[Candidate]:
    """Every candidate ``on`` with its false alarms per minute and missed share,
    events cut per session from the vision ``label`` (rows in any order);
    sessions grouped into kinds by their ``placements`` (:func:`session_kind`;
    None: one kind)."""
    sessions = np.asarray(sessions)
    per_session = []
    for sid in np.unique(sessions):
        idx = np.flatnonzero(sessions == sid)
        idx = idx[np.argsort(t_ns[idx], kind="stable")]
        kind = "all" if placements is None else session_kind(placements[idx[0]])
        per_session.append((kind, np.asarray(t_ns[idx], np.int64), np.asarray(probability[idx], float), np.asarray(label[idx], np.int8)))
    out = []
    for on in candidates:
        th = Thresholds(on=on, off=round(max(0.05, on - gap), 4), min_hold_s=min_hold_s)
        by_kind: dict[str, list[StreamEvents]] = {}
        for kind, t, p, y in per_session:
            by_kind.setdefault(kind, []).append(stream_events(y, apply_hysteresis(p, t, th), t, events))
        pooled = pool([s for streams in by_kind.values() for s in streams])
        worst = max(pool(streams).get("false_alarms_per_min", 0.0) for streams in by_kind.values())
        out.append(Candidate(th, pooled.get("false_alarms_per_min", 0.0), pooled.get("missed_share", 0.0), worst))
    return out


def pick(candidates: list[Candidate], max_false_alarms_per_min: float) -> Thresholds:
    """The lowest ``on`` within the false-alarm budget in every kind, else the
    fewest false alarms in the worst kind (then overall, then the lower ``on``)."""
    within = [c for c in candidates if c.worst_kind_false_alarms_per_min <= max_false_alarms_per_min]
    if within:
        return min(within, key=lambda c: c.thresholds.on).thresholds
    return min(candidates, key=lambda c: (c.worst_kind_false_alarms_per_min, c.false_alarms_per_min, c.thresholds.on)).thresholds


def choose(
    cfg: ModelConfig,
    events: EventsConfig,
    label: np.ndarray,
    probability: np.ndarray,
    sessions: np.ndarray | None,
    t_ns: np.ndarray | None,
    placements: np.ndarray | None = None,
) -> Thresholds:
    """The thresholds of ``cfg.threshold_rule`` from out-of-fold ``probability``;
    the events rule needs whole sessions (``sessions`` and ``t_ns``), else the ROC rule."""
    if cfg.threshold_rule == "events" and sessions is not None and t_ns is not None:
        scored = score_candidates(sessions, t_ns, label, probability, events, cfg.threshold_gap, placements=placements)
        return pick(scored, cfg.threshold_max_false_alarms_per_min)
    return choose_thresholds(
        label, probability, gap=cfg.threshold_gap, prefer_on=cfg.threshold_prefer_on, j_tolerance=cfg.threshold_j_tolerance
    )
