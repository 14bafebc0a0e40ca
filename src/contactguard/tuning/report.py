"""Tune reports: ``reports/tune/<library>.json`` and markdown tables in the
layout of the paper's Table 1 (one column per configuration; k-fold and
grouped scores side by side), and the table of all libraries. When the grid
holds the paper's Table 1 cells (experiment=paper), each library's report
also sets them beside the paper's published values (``tuning.paper_table1``)."""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from contactguard.tuning import paper_table1
from contactguard.tuning.search import SearchResult


def search_report(result: SearchResult, **context: Any) -> dict[str, Any]:
    """The JSON the evaluation reads: ``chosen[select_by]["mean"]`` is the CV score."""
    c = result.chosen
    return {
        "library": result.library,
        "select_by": result.select_by,
        "chosen": {
            "params": c.knobs.to_dict(),
            "grouped": c.scores["grouped"].to_dict(),
            "kfold": c.scores["kfold"].to_dict(),
            "fit_time_s": c.fit_time_s,
            "stage": c.stage,
        },
        **context,
        "wall_time_s": result.wall_time_s,
        "stage1": [r.to_dict() for r in result.stage1],
        "table": [r.to_dict() for r in result.stage2],
    }


def _pct(x: float) -> str:
    return f"{100 * x:.1f}"


def _std(x: float) -> str:
    return f"{100 * x:.2f}"


def _row(label: str, cells: Iterable[str]) -> str:
    return "| " + " | ".join([label, *cells]) + " |"


def config_table(rows: list[dict[str, Any]], chosen: dict[str, Any] | None, select_by: str, knobs: list[str]) -> str:
    """Configurations as columns, as in the paper's Table 1; the chosen one in bold."""
    is_chosen = [chosen is not None and r["params"] == chosen for r in rows]

    def cells(values: list[str]) -> list[str]:
        return [f"**{v}**" if b else v for v, b in zip(values, is_chosen, strict=True)]

    names = {
        "n_estimators": "Estimators",
        "max_depth": "Max depth",
        "learning_rate": "Learning rate",
        "max_features": "Max features",
        "subsample": "Sub-sample",
    }
    lines = [_row("", [f"#{i + 1}" for i in range(len(rows))]), _row("---", ["---"] * len(rows))]
    for k in knobs:
        lines.append(_row(names[k], cells([f"{r['params'][k]:g}" if not isinstance(r["params"][k], str) else r["params"][k] for r in rows])))
    for kind, title in (("kfold", "k-fold"), ("grouped", "leave-one-placement-out")):
        mark = " (selects)" if kind == select_by else ""
        lines.append(_row(f"{title} mean accuracy (%){mark}", cells([_pct(r[kind]["mean"]) for r in rows])))
        lines.append(_row(f"{title} std. deviation (%)", cells([_std(r[kind]["std"]) for r in rows])))
    if all("fit_time_s" in r for r in rows):  # the reports DVC tracks hold no timing (see reports/timings/tune/)
        lines.append(_row("Training time per fit (s)", cells([f"{r['fit_time_s']:.2f}" for r in rows])))
    return "\n".join(lines)


def library_markdown(report: dict[str, Any]) -> str:
    lib = report["library"]
    chosen = report["chosen"]["params"]
    sel = report["select_by"]
    data = report.get("data", {})
    cv = report.get("cv", {})
    parts = [
        f"## {lib}",
        "",
        f"Chosen by {sel} cross-validation (highest mean, then lowest std): "
        + ", ".join(f"{k}={v}" for k, v in chosen.items())
        + f". Rows tuned on: {data.get('rows_tuned', '?')} of {data.get('rows_total', '?')}; "
        f"k-fold k={cv.get('k', '?')}, grouped folds: {cv.get('n_grouped', '?')}.",
        "",
        "Stage 1 (n_estimators x max_depth):",
        "",
        config_table(report["stage1"], None, sel, ["n_estimators", "max_depth", "learning_rate", "max_features", "subsample"]),
        "",
        f"Stage 2 (the paper's Table 1) at n_estimators={chosen['n_estimators']}, max_depth={chosen['max_depth']}:",
        "",
        config_table(report["table"], chosen, sel, ["learning_rate", "max_features", "subsample"]),
        "",
    ]
    comparison = paper_table1.compare(report)
    if comparison is not None:
        parts += ["Beside the paper's Table 1:", "", paper_table1.comparison_markdown(comparison), ""]
    if report.get("notes"):
        parts += [f"Note: {n}" for n in report["notes"]] + [""]
    return "\n".join(parts)


def summary_table(reports: list[dict[str, Any]]) -> str:
    lines = [
        "| library | chosen (n_est, depth, lr, max_features, subsample) | k-fold mean ± std (%) | grouped mean ± std (%) |",
        "| --- | --- | --- | --- |",
    ]
    for r in reports:
        c = r["chosen"]
        p = c["params"]
        knobs = f"{p['n_estimators']}, {p['max_depth']}, {p['learning_rate']:g}, {p['max_features']}, {p['subsample']:g}"
        lines.append(
            f"| {r['library']} | {knobs} | {_pct(c['kfold']['mean'])} ± {_std(c['kfold']['std'])} | "
            f"{_pct(c['grouped']['mean'])} ± {_std(c['grouped']['std'])} |"
        )
    return "\n".join(lines)


def combined_markdown(reports: list[dict[str, Any]]) -> str:
    sel = sorted({r["select_by"] for r in reports})
    head = [
        "# Hyper-parameter tuning",
        "",
        f"Scores are accuracies at P >= 0.5; chosen by {', '.join(sel)} cross-validation. "
        "k-fold shuffles neighbouring samples into train and test; leave-one-placement-out "
        "measures a new place.",
        "",
        summary_table(reports),
        "",
    ]
    return "\n".join(head + [library_markdown(r) for r in reports])


def read_reports(report_paths: Iterable[str | Path]) -> list[dict[str, Any]]:
    """The tune reports at ``report_paths``, in that order; refuses a file that is not one."""
    from contactguard.errors import ContactguardError
    from contactguard.io import read_json

    out = []
    for p in report_paths:
        data = read_json(p, ContactguardError, "rerun 'dvc repro tune'")
        if not (isinstance(data, dict) and {"library", "chosen", "table"} <= data.keys()):
            raise ContactguardError(f"{p}: not a tune report (expected 'library', 'chosen' and 'table'); rerun 'dvc repro tune'")
        out.append(data)
    return out


def write_combined_table(report_paths: Iterable[str | Path], target: str | Path) -> Path:
    """Write the table of the libraries whose tune reports are at ``report_paths``
    (``reports/tune/table.md``)."""
    from contactguard.io import write_text_atomically

    return write_text_atomically(combined_markdown(read_reports(report_paths)), target)


