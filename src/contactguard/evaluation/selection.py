"""Which library wins, and whether it may ship.

The winner is chosen on the offline data alone: the best cross-validated
score from tuning (``reports/tune/<library>.json``: ``chosen[select_by]["mean"]``)
among the libraries whose out-of-fold predictions (grouped, from train:
``metadata.json`` ``cv.out_of_fold``) pass the gates, or among all when none
does (``evaluate.cv_gates``). The unseen sessions are never used to choose,
only to gate: the winner becomes ``champion`` only when its unseen figures
pass every configured gate.
"""

from __future__ import annotations

import math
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


def choose_winner(
    scores: list[CvScore], fit_time_s: dict[str, float] | None = None, eligible: set[str] | None = None
) -> CvScore:
    """Highest cross-validated mean among the ``eligible`` libraries (all when
    None or when none of them is scored); ties go to the smaller spread, then
    the faster fit, then the order of ``model.libraries``."""
    if not scores:
        raise ContactguardError("no trained library to choose from; check model.libraries in conf/model")
    if eligible is not None:
        scores = [s for s in scores if s.library in eligible] or scores
    kinds = {s.select_by for s in scores}
    if len(kinds) > 1:
        raise ContactguardError(
            f"tune reports select by different scores ({sorted(kinds)}); rerun 'dvc repro tune' so all use cv.select_by"
        )
    fit = fit_time_s or {}
    order = {s.library: i for i, s in enumerate(scores)}
    return min(
        scores,
        key=lambda s: (
            -round(s.mean, 12),
            s.std if s.std is not None else math.inf,
            fit.get(s.library, math.inf),
            order[s.library],
        ),
    )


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
