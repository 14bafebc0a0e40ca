"""The paper's Table 1, as data, and our tune results beside it cell by cell.

Source: the paper's LaTeX, Table 1 (``\\label{table:results}``, "K-fold (k=4)
cross validation results for hyper-parameter tuning"), rows "Mean Accuracy
(%)", "Std. Deviation (%)" and "Training Time (s)"; the cells are at
n_estimators=500 and max_depth=3, the pair its k-fold stage 1 chose (Results:
"yielded optimal performance with these parameters set to 500 and 3"), and
its chosen cell (bold) is learning rate 0.6, max features log2, sub-sample 1.0.
In the reference copy of the paper these are lines 117-122 of
``000_47720339bab6c79a.txt``.

``experiment=paper`` tunes the same grid (conf/experiment/paper.yaml), so its
stage-2 table holds these cells; :func:`compare` pairs them and
:func:`comparison_markdown` writes the table and a generated note on where
the pattern differs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from contactguard.tuning.search import MEAN_DECIMALS

SOURCE = "the paper's Table 1 (K-fold (k=4) cross validation results, n_estimators=500, max_depth=3)"
PAPER_N_ESTIMATORS = 500
PAPER_MAX_DEPTH = 3


@dataclass(frozen=True)
class PaperCell:
    learning_rate: float
    max_features: str
    subsample: float
    mean_pct: float  # k-fold mean accuracy, %
    std_pct: float  # k-fold standard deviation, percentage points
    train_time_s: float  # the paper's training time (its machine)


# in the table's column order: learning rate, then max features, then sub-sample
TABLE1 = (
    PaperCell(0.2, "all", 1.0, 97.8, 0.05, 108.0),
    PaperCell(0.2, "all", 0.2, 97.8, 0.07, 65.3),
    PaperCell(0.2, "log2", 1.0, 97.7, 0.07, 47.5),
    PaperCell(0.2, "log2", 0.2, 97.5, 0.03, 40.4),
    PaperCell(0.6, "all", 1.0, 97.7, 1.48, 94.7),
    PaperCell(0.6, "all", 0.2, 98.2, 0.14, 64.2),
    PaperCell(0.6, "log2", 1.0, 98.6, 0.04, 46.1),
    PaperCell(0.6, "log2", 0.2, 98.0, 0.20, 40.0),
    PaperCell(1.0, "all", 1.0, 97.0, 2.06, 77.9),
    PaperCell(1.0, "all", 0.2, 93.5, 6.95, 64.5),
    PaperCell(1.0, "log2", 1.0, 82.1, 18.0, 41.9),
    PaperCell(1.0, "log2", 0.2, 97.9, 0.23, 37.9),
)
PAPER_CHOSEN = TABLE1[6]

# a cell is "unstable" when its folds spread this much (percentage points) or its
# mean falls this far below the table's best. The paper's eight steady cells
# keep std <= 0.23 and means within 1.1 points of its best; its lr 0.6/all/1.0
# (± 1.48) and lr 1/all/1.0 (± 2.06) are past the first, lr 1/all/0.2 (93.5 ±
# 6.95) and lr 1/log2/1.0 (82.1 ± 18.0) far past both
UNSTABLE_STD_PCT = 1.0
UNSTABLE_DROP_PCT = 2.0


def _key(lr: float, max_features: str, subsample: float) -> tuple[float, str, float]:
    return round(float(lr), 6), str(max_features), round(float(subsample), 6)


def compare(report: dict[str, Any]) -> dict[str, Any] | None:
    """The paper's cells in ``report["table"]`` (a reports/tune/<lib>.json), each
    with the paper's and our k-fold mean and std (%), the difference, and our
    leave-one-placement-out mean; None unless the table holds all twelve (a
    default run's grid shares a cell or two at other n_estimators: no comparison)."""
    ours = {_key(r["params"]["learning_rate"], r["params"]["max_features"], r["params"]["subsample"]): r for r in report.get("table", [])}
    if any(_key(c.learning_rate, c.max_features, c.subsample) not in ours for c in TABLE1):
        return None
    rows = []
    for cell in TABLE1:
        r = ours[_key(cell.learning_rate, cell.max_features, cell.subsample)]
        mean, std = 100 * float(r["kfold"]["mean"]), 100 * float(r["kfold"]["std"])
        rows.append(
            {
                "learning_rate": cell.learning_rate,
                "max_features": cell.max_features,
                "subsample": cell.subsample,
                "paper_mean_pct": cell.mean_pct,
                "paper_std_pct": cell.std_pct,
                "ours_mean_pct": mean,
                "ours_std_pct": std,
                "difference_pct": mean - cell.mean_pct,
                "ours_grouped_mean_pct": 100 * float(r["grouped"]["mean"]) if "grouped" in r else math.nan,
                "ours_grouped_std_pct": 100 * float(r["grouped"]["std"]) if "grouped" in r else math.nan,
                "paper_chosen": cell == PAPER_CHOSEN,
            }
        )
    first = report["table"][0]["params"]
    return {
        "library": report.get("library", "?"),
        "n_estimators": first.get("n_estimators"),
        "max_depth": first.get("max_depth"),
        "chosen": report.get("chosen", {}).get("params"),
        "select_by": report.get("select_by"),
        "cells": rows,
        "notes": pattern_notes(rows, first.get("n_estimators"), first.get("max_depth")),
    }


def _unstable(means: np.ndarray, stds: np.ndarray) -> np.ndarray:
    return (stds >= UNSTABLE_STD_PCT) | (means <= means.max() - UNSTABLE_DROP_PCT)


def pattern_notes(rows: list[dict[str, Any]], n_estimators: Any = None, max_depth: Any = None) -> list[str]:
    """Where our pattern over the cells differs from the paper's (generated from the figures)."""
    from scipy.stats import spearmanr

    labels = [f"lr {r['learning_rate']:g}, {r['max_features']}, sub-sample {r['subsample']:g}" for r in rows]
    pm = np.array([r["paper_mean_pct"] for r in rows])
    ps = np.array([r["paper_std_pct"] for r in rows])
    om = np.array([r["ours_mean_pct"] for r in rows])
    os_ = np.array([r["ours_std_pct"] for r in rows])
    diff = om - pm
    notes = []
    if (n_estimators, max_depth) != (PAPER_N_ESTIMATORS, PAPER_MAX_DEPTH) and n_estimators is not None:
        notes.append(
            f"our cells are at n_estimators={n_estimators}, max_depth={max_depth} (our stage 1's choice); "
            f"the paper's at {PAPER_N_ESTIMATORS} and {PAPER_MAX_DEPTH}."
        )
    notes.append(
        f"over the {len(rows)} cells ours are {diff.mean():+.1f} points from the paper's on average "
        f"(from {diff.min():+.1f} at {labels[int(diff.argmin())]} to {diff.max():+.1f} at {labels[int(diff.argmax())]}); "
        f"the paper's means span {pm.min():.1f}-{pm.max():.1f} %, ours {om.min():.1f}-{om.max():.1f} %."
    )
    pu, ou = _unstable(pm, ps), _unstable(om, os_)
    rule = f"std >= {UNSTABLE_STD_PCT:g} points or mean >= {UNSTABLE_DROP_PCT:g} points below the table's best"
    both = [lab for lab, a, b in zip(labels, pu, ou, strict=True) if a and b]
    only_paper = [lab for lab, a, b in zip(labels, pu, ou, strict=True) if a and not b]
    only_ours = [lab for lab, a, b in zip(labels, pu, ou, strict=True) if b and not a]
    if not (both or only_paper or only_ours):
        notes.append(f"no cell is unstable ({rule}) in either table.")
    else:
        if both:
            notes.append(f"unstable ({rule}) in both: {'; '.join(both)}.")
        if only_paper:
            shown = "; ".join(f"{lab} (paper {pm[labels.index(lab)]:.1f} ± {ps[labels.index(lab)]:.2f}, ours {om[labels.index(lab)]:.1f} ± {os_[labels.index(lab)]:.2f})" for lab in only_paper)
            notes.append(f"unstable ({rule}) in the paper only: {shown}.")
        if only_ours:
            shown = "; ".join(f"{lab} (ours {om[labels.index(lab)]:.1f} ± {os_[labels.index(lab)]:.2f}, paper {pm[labels.index(lab)]:.1f} ± {ps[labels.index(lab)]:.2f})" for lab in only_ours)
            notes.append(f"unstable ({rule}) in ours only: {shown}.")
    # the tune stage's rule (search.choose): means compared to 0.01 point, then std, then grid order
    def best(means: np.ndarray, stds: np.ndarray) -> int:
        return int(np.lexsort((np.arange(len(means)), np.round(stds, MEAN_DECIMALS), -np.round(means, MEAN_DECIMALS - 2)))[0])

    best_paper, best_ours = best(pm, ps), best(om, os_)
    if best_paper == best_ours:
        notes.append(f"the best cell by the paper's rule (highest k-fold mean to 0.01 point, then lowest std) is the same: {labels[best_ours]}.")
    else:
        notes.append(
            f"the best cell by the paper's rule (highest k-fold mean to 0.01 point, then lowest std) differs: the paper's {labels[best_paper]}, "
            f"ours {labels[best_ours]} ({om[best_ours]:.1f} ± {os_[best_ours]:.2f}; ours at the paper's cell {om[best_paper]:.1f} ± {os_[best_paper]:.2f})."
        )
    if len(rows) >= 3 and np.ptp(om) > 0 and np.ptp(pm) > 0:
        rho = float(spearmanr(pm, om).statistic)
        notes.append(f"rank correlation of the cells' means (Spearman): {rho:+.2f}.")
    return notes


def comparison_markdown(comparison: dict[str, Any]) -> str:
    """The cell-by-cell table and its notes (a section of reports/tune/<lib>.md)."""
    lines = [
        f"Against {SOURCE}: k-fold accuracy, ours as mean ± std over the folds; "
        "the paper's chosen cell in bold; leave-one-placement-out for reference (the paper did not measure it).",
        "",
        "| learning rate | max features | sub-sample | paper (%) | ours k-fold (%) | difference (points) | ours leave-one-placement-out (%) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in comparison["cells"]:
        cells = [
            f"{r['learning_rate']:g}", r["max_features"], f"{r['subsample']:g}",
            f"{r['paper_mean_pct']:.1f} ± {r['paper_std_pct']:.2f}",
            f"{r['ours_mean_pct']:.1f} ± {r['ours_std_pct']:.2f}",
            f"{r['difference_pct']:+.1f}",
            f"{r['ours_grouped_mean_pct']:.1f} ± {r['ours_grouped_std_pct']:.2f}" if math.isfinite(r["ours_grouped_mean_pct"]) else "n/a",
        ]
        if r["paper_chosen"]:
            cells = [f"**{c}**" for c in cells]
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines += [f"- {n}" for n in comparison["notes"]]
    return "\n".join(lines)
