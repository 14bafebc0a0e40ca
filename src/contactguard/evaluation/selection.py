"""Which library wins, and whether it may ship.

The winner is chosen on the offline data alone. Among the libraries whose
out-of-fold predictions (grouped, from train: ``metadata.json``
``cv.out_of_fold``) pass the gates (``evaluate.cv_gates``), it is the first by
``evaluate.rank_by``: by default the shortest out-of-fold p95 detection
latency against the vision labels, then the best cross-validated score from
tuning (``reports/tune/<library>.json``: ``chosen[select_by]["mean"]``). When
none passes, or without the gates, it is the best cross-validated score. The
unseen sessions are never used to choose, only to gate: the winner becomes
``champion`` only when its unseen figures pass every configured gate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from contactguard.errors import ContactguardError
from contactguard.io import read_json
from contactguard.evaluation.config import GatesConfig


@dataclass(frozen=True)
class CvScore:
    library: str
    select_by: str  # "grouped" or "kfold"
    mean: float
    std: float | None
    report: dict[str, Any]


def read_cv_score(path: str | Path, library: str) -> CvScore:
    """The chosen configuration's cross-validated score from a tune report."""
    p = Path(path)
    report = read_json(p, ContactguardError, f"tune {library} first ('dvc repro tune')")
    select_by = report.get("select_by")
    chosen = report.get("chosen", {})
    try:
        entry = chosen[select_by]
        mean = float(entry["mean"])
    except (KeyError, TypeError, ValueError):
        raise ContactguardError(
            f"{p}: expected chosen[select_by]['mean'] with select_by at the top level (select_by={select_by!r}); rerun 'dvc repro tune'"
        ) from None
    if not math.isfinite(mean):
        raise ContactguardError(f"{p}: chosen[{select_by!r}]['mean'] is {mean}; rerun 'dvc repro tune'")
    std = entry.get("std")
    return CvScore(library, str(select_by), mean, float(std) if std is not None else None, report)


# what the eligible libraries may be ranked by, in words: "cv" (the
# cross-validated score, highest first), then out-of-fold event figures (lowest first)
RULE_WORDS = {
    "cv": "the best cross-validated score",
    "latency_p95_ms": "the shortest out-of-fold p95 detection latency",
    "latency_median_ms": "the shortest out-of-fold median detection latency",
    "false_alarms_per_min": "the fewest out-of-fold false alarms a minute",
    "missed_share": "the fewest out-of-fold missed contacts",
}
RANK_FIGURES = tuple(name for name in RULE_WORDS if name != "cv")


def choose_winner(
    scores: list[CvScore],
    fit_time_s: dict[str, float] | None = None,
    eligible: set[str] | None = None,
    rank_by: Sequence[str] = ("cv",),
    out_of_fold: dict[str, dict[str, Any]] | None = None,
) -> CvScore:
    """The first of the ``eligible`` libraries by ``rank_by``, in order: "cv"
    (the cross-validated mean, highest first) or one of :data:`RANK_FIGURES`
    read from ``out_of_fold[library]`` (lowest first; unmeasured last). Ties go
    down the list, then to the smaller spread, the faster fit, the order of
    ``model.libraries``. When ``eligible`` is None or holds none of them, the
    highest cross-validated mean among all: an event figure only ranks
    detectors that pass the gates (one that misses half the contacts can be
    quick on the rest)."""
    if not scores:
        raise ContactguardError("no trained library to choose from; check model.libraries in conf/model")
    unknown = [name for name in rank_by if name != "cv" and name not in RANK_FIGURES]
    if unknown:
        raise ContactguardError(f"evaluate.rank_by: unknown {unknown}; use cv or {', '.join(RANK_FIGURES)}")
    gated = [s for s in scores if s.library in eligible] if eligible is not None else []
    if gated:
        scores = gated
    else:
        rank_by = ("cv",)
    kinds = {s.select_by for s in scores}
    if len(kinds) > 1:
        raise ContactguardError(
            f"tune reports select by different scores ({sorted(kinds)}); rerun 'dvc repro tune' so all use cv.select_by"
        )
    fit = fit_time_s or {}
    order = {s.library: i for i, s in enumerate(scores)}
    figures = out_of_fold or {}

    def rank(s: CvScore, name: str) -> float:
        if name == "cv":
            return -round(s.mean, 12)
        value = figures.get(s.library, {}).get(name)
        return round(float(value), 9) if value is not None and math.isfinite(value) else math.inf

    return min(
        scores,
        key=lambda s: (
            *(rank(s, name) for name in rank_by),
            s.std if s.std is not None else math.inf,
            fit.get(s.library, math.inf),
            order[s.library],
        ),
    )


def rule_phrase(rank_by: Sequence[str]) -> str:
    """``evaluate.rank_by`` in words, for the model card."""
    return ", then ".join(RULE_WORDS[name] for name in rank_by)


def rule_reason(rank_by: Sequence[str], cv: CvScore, figures: dict[str, Any]) -> str:
    """Why the winner won, with its figures: the registry's promotion reason."""
    parts = []
    for name in rank_by:
        if name == "cv":
            parts.append(f"{RULE_WORDS[name]} ({cv.select_by} {cv.mean:.4f})")
        else:
            value = figures.get(name)
            shown = "not measured" if value is None else (f"{value:.4g} ms" if name.startswith("latency") else f"{value:.4g}")
            parts.append(f"{RULE_WORDS[name]} ({shown} against the vision labels)")
    return ", then ".join(parts)


def out_of_fold_figures(metadata: dict[str, Any]) -> dict[str, Any]:
    """A trained model's overall out-of-fold figures, events against the vision
    labels (:func:`vision_view`; empty when not measured): what ``rank_by`` reads."""
    oof = (metadata.get("cv") or {}).get("out_of_fold")
    return vision_view(oof) if oof else {}


def _fmt(x: float) -> str:
    return f"{x:.3g}"


def cv_gate_failures(metadata: dict[str, Any], gates: GatesConfig) -> list[str]:
    """:func:`gate_failures` of a trained model's out-of-fold figures
    (``metadata["cv"]["out_of_fold"]``, its ``by_kind``: obstacle placements,
    probe, free sweeps), events against the vision labels (:func:`vision_view`);
    not measured fails every gate, and so does a model
    trained before out of fold was measured per kind when the per-kind gate is on."""
    oof = (metadata.get("cv") or {}).get("out_of_fold")
    if not oof:
        return ["out-of-fold figures not measured (set model.oof_max_rows: null and rerun train)"]
    if gates.min_kind_balanced_accuracy is not None and not oof.get("by_kind"):
        return ["out-of-fold figures per kind not measured (rerun train)"]
    by_kind = {kind: vision_view(block) for kind, block in (oof.get("by_kind") or {}).items()}
    return gate_failures({"overall": vision_view(oof), "by_kind": by_kind}, gates)


def vision_view(block: dict[str, Any]) -> dict[str, Any]:
    """``block`` with its event figures against the vision labels (the ``*_vision``
    keys) in place of those against ground truth: the winner is chosen with what
    a lab has, so the simulator's truth measures the choice but never makes it."""
    out = {k: v for k, v in block.items() if k != "by_kind"}
    for key, value in block.items():
        if key.endswith("_vision"):
            out[key[: -len("_vision")]] = value
    if "events_vs_ground_truth" in out:
        out["events_vs_ground_truth"] = 0
    return out


def is_contact_free(block: dict[str, Any]) -> bool:
    """A kind whose reference (ground truth where recorded) holds no contact event: free sweeps."""
    return block.get("n_events") == 0


def gate_failures(metrics: dict[str, Any], gates: GatesConfig) -> list[str]:
    """Why a model may not be champion, one phrase per failed gate (empty: it passes).

    ``metrics`` is one library's evaluation (``overall`` and ``by_kind``;
    event figures against ground truth where recorded). Gates read the point
    values; the intervals beside them say how sure the verdict is. A kind
    without any contact (free sweeps) has no balanced accuracy: it must reach
    the per-kind bound in specificity (1 - ``alarm_share_free_motion``) and
    stay within the false-alarm bound. A gate whose figure could not be
    measured fails: an unmeasured safety figure is not a passed one.
    """
    overall = metrics.get("overall", {})
    out: list[str] = []

    def at_least(value: float | None, bound: float | None, what: str) -> None:
        if bound is None:
            return
        if value is None:
            out.append(f"{what} could not be measured (gate >= {_fmt(bound)})")
        elif value < bound:
            out.append(f"{what} {_fmt(value)} < {_fmt(bound)}")

    def at_most(value: float | None, bound: float | None, what: str) -> None:
        if bound is None:
            return
        if value is None:
            out.append(f"{what} could not be measured (gate <= {_fmt(bound)})")
        elif value > bound:
            out.append(f"{what} {_fmt(value)} > {_fmt(bound)}")

    at_least(overall.get("balanced_accuracy"), gates.min_balanced_accuracy, "balanced accuracy")
    at_most(overall.get("false_alarms_per_min"), gates.max_false_alarms_per_min, "false alarms per minute")
    at_most(overall.get("missed_share"), gates.max_missed_share, "missed contact share")
    at_most(overall.get("latency_p95_ms"), gates.max_latency_p95_ms, "p95 detection latency (ms)")
    if gates.min_kind_balanced_accuracy is not None:
        for kind, block in sorted(metrics.get("by_kind", {}).items()):
            if is_contact_free(block):
                share = block.get("alarm_share_free_motion")
                at_least(None if share is None else 1.0 - share, gates.min_kind_balanced_accuracy, f"specificity on {kind}")
                at_most(block.get("false_alarms_per_min"), gates.max_false_alarms_per_min, f"false alarms per minute on {kind}")
            else:
                at_least(block.get("balanced_accuracy"), gates.min_kind_balanced_accuracy, f"balanced accuracy on {kind}")
    return out
