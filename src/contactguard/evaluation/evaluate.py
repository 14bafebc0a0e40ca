"""Evaluate one trained model on the unseen sessions, against the vision labels
(as in the paper) and, where recorded, against the simulator's ground truth.

The unseen table is docs/architecture.md's ``data/processed/unseen.parquet``:
``session_id, placement_id, material, role, t_ns``, the feature columns,
``label`` (vision), ``gt_contact`` (-1 where none was recorded).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from contactguard.decision import Thresholds, apply_hysteresis
from contactguard.errors import DatasetError
from contactguard.evaluation.config import EvaluateConfig
from contactguard.evaluation.intervals import balanced_accuracy_interval, confusion_counts, event_intervals
from contactguard.evaluation.metrics import decision_metrics, headline_events, pool, sample_metrics, stream_events

REQUIRED_COLUMNS = ("session_id", "material", "t_ns", "label", "gt_contact")


@dataclass
class SessionTrace:
    """One unseen session as the model saw it: what Fig. 4 of the paper plots."""

    session_id: str
    material: str
    t_ns: np.ndarray
    probability: np.ndarray
    decision: np.ndarray  # int8, the hysteresis state
    label: np.ndarray  # int8, vision
    ground_truth: np.ndarray | None  # int8, or None where the session has none
    force_n: np.ndarray | None = None  # the recording's contact force (gt_force_n), where it has one

    @property
    def has_ground_truth(self) -> bool:
        return self.ground_truth is not None


@dataclass
class ModelEvaluation:
    library: str
    thresholds: Thresholds
    # {"overall": {...}, "by_kind": {kind: {...}}, "ground_truth": {"overall", "by_kind"}}
    metrics: dict[str, dict]
    traces: list[SessionTrace] = field(repr=False)


def check_unseen(table: pd.DataFrame, source: str) -> None:
    missing = [c for c in REQUIRED_COLUMNS if c not in table.columns]
    if missing:
        raise DatasetError(f"{source}: columns {missing} are missing; rebuild it with 'dvc repro align'")
    if table.empty:
        raise DatasetError(f"{source}: holds no samples; the evaluation needs unseen sessions (check sim/source config)")


def sessions(table: pd.DataFrame) -> Iterator[tuple[str, str, pd.DataFrame]]:
    """(session_id, material, rows sorted by time) for each session."""
    for sid, rows in table.groupby("session_id", sort=True):
        rows = rows.sort_values("t_ns", kind="stable")
        yield str(sid), str(rows["material"].iloc[0]), rows


def traces_for(
    table: pd.DataFrame, probability: Callable[[pd.DataFrame], np.ndarray], thresholds: Thresholds
) -> list[SessionTrace]:
    """Run the model over each session and apply the shared hysteresis per session."""
    out = []
    for sid, material, rows in sessions(table):
        t = rows["t_ns"].to_numpy(dtype=np.int64)
        p = probability(rows)
        gt = rows["gt_contact"].to_numpy(dtype=np.int8)
        out.append(
            SessionTrace(
                session_id=sid,
                material=material,
                t_ns=t,
                probability=p,
                decision=apply_hysteresis(p, t, thresholds),
                label=rows["label"].to_numpy(dtype=np.int8),
                ground_truth=gt if (gt >= 0).any() else None,
                force_n=recorded_force(rows),
            )
        )
    return out


def recorded_force(rows: pd.DataFrame) -> np.ndarray | None:
    """The rows' contact force (``gt_force_n``), N, or None where the recording has no force topic."""
    if "gt_force_n" not in rows:
        return None
    f = rows["gt_force_n"].to_numpy(dtype=np.float64)
    return f if np.isfinite(f).any() else None


def _block(
    traces: list[SessionTrace], reference: Callable[[SessionTrace], np.ndarray | None], cfg: EvaluateConfig
) -> dict[str, Any] | None:
    """Sample and event metrics of ``traces`` against one reference (vision or
    truth), each headline figure with its 95 % interval (:mod:`.intervals`);
    against the truth, the force at detection where a session recorded one."""
    ys, ps, ds, streams, counts = [], [], [], [], []
    for tr in traces:
        y = reference(tr)
        if y is None:
            continue
        keep = y >= 0  # ground truth may be missing on some rows
        y, t, p, d = y[keep], tr.t_ns[keep], tr.probability[keep], tr.decision[keep]
        if len(y) == 0:
            continue
        ys.append(y)
        ps.append(p)
        ds.append(d)
        force = tr.force_n[keep] if tr.force_n is not None and reference is _truth else None
        streams.append(stream_events(y, d, t, cfg.events, force))
        finite = np.isfinite(p)  # as sample_metrics: NaN probabilities are left out
        counts.append(confusion_counts(y[finite], p[finite] >= cfg.sample_threshold))
    if not ys:
        return None
    y_all, p_all, d_all = np.concatenate(ys), np.concatenate(ps), np.concatenate(ds)
    out: dict[str, Any] = (
        sample_metrics(y_all, p_all, cfg.sample_threshold)
        | decision_metrics(y_all, d_all)
        | pool(streams)
        | event_intervals(streams, cfg.intervals)
        | {"n_sessions": float(len(ys))}
    )
    if "balanced_accuracy" in out:
        out |= balanced_accuracy_interval(counts, cfg.intervals)
    return out


def _overall_and_by_kind(
    traces: list[SessionTrace], reference: Callable[[SessionTrace], np.ndarray | None], cfg: EvaluateConfig
) -> dict[str, Any] | None:
    overall = _block(traces, reference, cfg)
    if overall is None:
        return None
    by_kind = {}
    for kind in sorted({tr.material for tr in traces}):
        block = _block([tr for tr in traces if tr.material == kind], reference, cfg)
        if block is not None:
            by_kind[kind] = block
    return {"overall": overall, "by_kind": by_kind}


def _vision(tr: SessionTrace) -> np.ndarray:
    return tr.label


def _truth(tr: SessionTrace) -> np.ndarray | None:
    return tr.ground_truth


def _headline(vision: dict[str, Any], truth: dict[str, Any] | None) -> dict[str, Any]:
    """``overall`` and ``by_kind`` of :func:`headline_events`: event figures against
    ground truth where each block's sessions all recorded it, ``*_vision`` beside them."""
    truth_kinds = (truth or {}).get("by_kind", {})
    return {
        "overall": headline_events(vision["overall"], (truth or {}).get("overall")),
        "by_kind": {k: headline_events(b, truth_kinds.get(k)) for k, b in vision["by_kind"].items()},
    }


def evaluate_traces(library: str, thresholds: Thresholds, traces: list[SessionTrace], cfg: EvaluateConfig) -> ModelEvaluation:
    """``overall`` and ``by_kind``: sample figures against the vision labels (as in
    the paper), event figures against the ground truth where every session of the
    block recorded it (``events_vs_ground_truth``) and against the vision labels
    as ``<figure>_vision``; ``ground_truth``: every figure against the truth,
    where any session recorded it."""
    vision = _overall_and_by_kind(traces, _vision, cfg)
    assert vision is not None  # every trace has vision labels
    truth = _overall_and_by_kind(traces, _truth, cfg)
    metrics: dict[str, dict] = _headline(vision, truth)
    if truth is not None:
        metrics["ground_truth"] = truth
    return ModelEvaluation(library, thresholds, metrics, traces)


def evaluate_model(
    table: pd.DataFrame,
    library: str,
    probability: Callable[[pd.DataFrame], np.ndarray],
    thresholds: Thresholds,
    cfg: EvaluateConfig,
) -> ModelEvaluation:
    """Evaluate one model (``probability``: rows -> P(collision)) on the unseen table."""
    return evaluate_traces(library, thresholds, traces_for(table, probability, thresholds), cfg)


def session_kind(placement_id: str) -> str:
    """The kind of an offline session from its placement id: ``p<i>`` an obstacle
    placement, ``probe<i>`` the stylus session, ``free<i>`` free sweeps with the
    obstacle removed; any other id is its own kind."""
    pid = str(placement_id)
    for prefix, kind in (("probe", "probe"), ("free", "free")):
        if pid.startswith(prefix):
            return kind
    if re.fullmatch(r"p\d+", pid):
        return "placement"
    return pid


def out_of_fold_metrics(
    sessions: np.ndarray,
    t_ns: np.ndarray,
    label: np.ndarray,
    probability: np.ndarray,
    thresholds: Thresholds,
    cfg: EvaluateConfig,
    ground_truth: np.ndarray | None = None,
    placements: np.ndarray | None = None,
    force_n: np.ndarray | None = None,
) -> dict[str, Any] | None:
    """The ``overall`` block of :func:`evaluate_traces` for out-of-fold
    probabilities of the offline sessions (each row predicted by a model that
    did not see its placement), with ``by_kind`` (:func:`session_kind` of each
    session's ``placements``) nested in it: the figures the gates read,
    measured without the unseen sessions. Event figures are against
    ``ground_truth`` (-1: none) where every session has it; ``force_n`` (the
    recorded force per row) adds the force at detection."""
    sessions = np.asarray(sessions)
    traces = []
    for sid in np.unique(sessions):
        idx = np.flatnonzero(sessions == sid)
        idx = idx[np.argsort(t_ns[idx], kind="stable")]
        t, p = np.asarray(t_ns[idx], dtype=np.int64), np.asarray(probability[idx], dtype=np.float64)
        gt = None if ground_truth is None else np.asarray(ground_truth[idx], dtype=np.int8)
        f = None if force_n is None else np.asarray(force_n[idx], dtype=np.float64)
        traces.append(
            SessionTrace(
                session_id=str(sid),
                material="offline" if placements is None else session_kind(placements[idx[0]]),
                t_ns=t,
                probability=p,
                decision=apply_hysteresis(p, t, thresholds),
                label=np.asarray(label[idx], dtype=np.int8),
                ground_truth=gt if gt is not None and (gt >= 0).any() else None,
                force_n=f if f is not None and np.isfinite(f).any() else None,
            )
        )
    vision = _overall_and_by_kind(traces, _vision, cfg)
    if vision is None:
        return None
    metrics = _headline(vision, _overall_and_by_kind(traces, _truth, cfg))
    return metrics["overall"] | ({"by_kind": metrics["by_kind"]} if placements is not None else {})


def label_quality(table: pd.DataFrame, cfg: EvaluateConfig) -> dict[str, dict] | None:
    """The vision labels measured against the simulator's ground truth.

    Read the event figures as: ``latency_*_ms`` is how late the camera label
    starts after the true contact; ``missed_share`` is the share of true
    contacts the camera never labelled; ``false_alarms_per_min`` counts
    labelled contacts that did not happen. None when no session recorded truth.
    """
    traces = []
    for sid, material, rows in sessions(table):
        gt = rows["gt_contact"].to_numpy(dtype=np.int8)
        if not (gt >= 0).any():
            continue
        label = rows["label"].to_numpy(dtype=np.int8)
        traces.append(
            SessionTrace(
                sid, material, rows["t_ns"].to_numpy(dtype=np.int64), label.astype(float), label, label, gt
            )
        )
    if not traces:
        return None

    def block(trs: list[SessionTrace]) -> dict[str, float]:
        ys, ls, streams = [], [], []
        for tr in trs:
            assert tr.ground_truth is not None
            keep = tr.ground_truth >= 0
            y, lab, t = tr.ground_truth[keep], tr.label[keep], tr.t_ns[keep]
            ys.append(y)
            ls.append(lab)
            streams.append(stream_events(y, lab, t, cfg.events))
        y_all, l_all = np.concatenate(ys), np.concatenate(ls)
        out = sample_metrics(y_all, l_all.astype(float), 0.5) | pool(streams) | event_intervals(streams, cfg.intervals)
        # a 0/1 "probability" makes AUCs and Brier meaningless for a label
        for key in ("roc_auc", "pr_auc", "brier", "n_nan"):
            out.pop(key, None)
        return out

    by_kind = {kind: block([t for t in traces if t.material == kind]) for kind in sorted({t.material for t in traces})}
    return {"overall": block(traces), "by_kind": by_kind}

