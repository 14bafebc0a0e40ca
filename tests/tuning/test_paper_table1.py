"""experiment=paper: each library's tune report sets its Table 1 beside the
paper's published values, cell by cell, and says where the pattern differs."""

from __future__ import annotations

from typing import Any

import pytest

from contactguard.tuning import paper_table1
from contactguard.tuning.report import combined_markdown, library_markdown


def _row(lr: float, mf: str, ss: float, mean: float, std: float, n_estimators: int = 500) -> dict[str, Any]:
    params = {"n_estimators": n_estimators, "max_depth": 3, "learning_rate": lr, "max_features": mf, "subsample": ss}
    return {
        "stage": 2, "params": params,
        "kfold": {"mean": mean, "std": std, "folds": [mean] * 4, "log_loss": 0.1, "held_out": [f"fold {k}" for k in range(4)]},
        "grouped": {"mean": mean - 0.03, "std": 0.05, "folds": [mean - 0.03] * 5, "log_loss": 0.3, "held_out": [f"p{k}" for k in range(5)]},
        "fit_time_s": 0.5, "cv_time_s": 2.0,
    }


def _report(rows: list[dict[str, Any]]) -> dict[str, Any]:
    best = max(rows, key=lambda r: r["kfold"]["mean"])
    return {
        "library": "lightgbm", "select_by": "kfold",
        "chosen": {"params": best["params"], "grouped": best["grouped"], "kfold": best["kfold"], "fit_time_s": 0.5, "stage": 2},
        "cv": {"k": 4, "n_grouped": 5}, "data": {"rows_tuned": 57000, "rows_total": 57000}, "notes": [], "wall_time_s": 30.0,
        "stage1": [{**_row(0.1, "all", 1.0, 0.97, 0.01), "stage": 1}], "table": rows,
    }


def _paper_like() -> list[dict[str, Any]]:
    """The paper's grid with its own figures, except two cells: ours is steady at
    lr 1 / log2 / 1.0 (the paper's 82.1 ± 18.0) and collapses at lr 0.6 / all / 0.2."""
    rows = []
    for c in paper_table1.TABLE1:
        mean, std = c.mean_pct / 100, c.std_pct / 100
        if (c.learning_rate, c.max_features, c.subsample) == (1.0, "log2", 1.0):
            mean, std = 0.980, 0.001
        if (c.learning_rate, c.max_features, c.subsample) == (0.6, "all", 0.2):
            mean, std = 0.900, 0.050
        rows.append(_row(c.learning_rate, c.max_features, c.subsample, mean, std))
    return rows


def test_the_paper_grid_gets_a_cell_by_cell_table_with_differences() -> None:
    md = library_markdown(_report(_paper_like()))
    assert "Beside the paper's Table 1" in md
    table = [line for line in md.splitlines() if line.startswith("| 0.") or line.startswith("| 1 ") or line.startswith("| **")]
    assert len(table) == 12
    # the paper's 82.1 ± 18.0 beside our 98.0 ± 0.10: +15.9 points
    assert "| 1 | log2 | 1 | 82.1 ± 18.00 | 98.0 ± 0.10 | +15.9 | 95.0 ± 5.00 |" in md
    assert "| 0.6 | all | 0.2 | 98.2 ± 0.14 | 90.0 ± 5.00 | -8.2 |" in md
    # the paper's chosen cell is bold, and an identical cell shows no difference
    assert "| **0.6** | **log2** | **1** | **98.6 ± 0.04** | **98.6 ± 0.04** | **+0.0** |" in md


def test_the_note_says_where_the_pattern_differs() -> None:
    comparison = paper_table1.compare(_report(_paper_like()))
    assert comparison is not None
    notes = " ".join(comparison["notes"])
    # the cells ours copies from the paper are unstable in both
    assert "unstable (std >= 1 points or mean >= 2 points below the table's best) in both: lr 0.6, all, sub-sample 1; lr 1, all, sub-sample 1; lr 1, all, sub-sample 0.2." in notes
    assert "in the paper only: lr 1, log2, sub-sample 1 (paper 82.1 ± 18.00, ours 98.0 ± 0.10)." in notes
    assert "in ours only: lr 0.6, all, sub-sample 0.2 (ours 90.0 ± 5.00, paper 98.2 ± 0.14)" in notes
    assert "best cell by the paper's rule (highest k-fold mean to 0.01 point, then lowest std) is the same: lr 0.6, log2, sub-sample 1" in notes


def test_cells_at_another_depth_or_size_are_flagged() -> None:
    rows = [_row(r["params"]["learning_rate"], r["params"]["max_features"], r["params"]["subsample"], r["kfold"]["mean"], r["kfold"]["std"], n_estimators=250) for r in _paper_like()]
    comparison = paper_table1.compare(_report(rows))
    assert comparison is not None
    assert comparison["notes"][0].startswith("our cells are at n_estimators=250, max_depth=3 (our stage 1's choice); the paper's at 500 and 3")


@pytest.mark.parametrize("drop", [0, 11])
def test_a_grid_without_all_the_papers_cells_gets_no_comparison(drop: int) -> None:
    rows = _paper_like()
    del rows[drop]
    report = _report(rows)
    assert paper_table1.compare(report) is None
    assert "Beside the paper's Table 1" not in library_markdown(report)


def test_the_combined_table_carries_each_librarys_comparison() -> None:
    md = combined_markdown([_report(_paper_like()), {**_report(_paper_like()[:4]), "library": "xgboost"}])
    assert md.count("Beside the paper's Table 1") == 1 and "| 1 | log2 | 1 | 82.1 ± 18.00 |" in md


def test_the_published_values_are_the_papers() -> None:
    # Table 1 of the paper, row by row (its LaTeX source)
    assert [c.mean_pct for c in paper_table1.TABLE1] == [97.8, 97.8, 97.7, 97.5, 97.7, 98.2, 98.6, 98.0, 97.0, 93.5, 82.1, 97.9]
    assert [c.std_pct for c in paper_table1.TABLE1] == [0.05, 0.07, 0.07, 0.03, 1.48, 0.14, 0.04, 0.20, 2.06, 6.95, 18.0, 0.23]
    assert paper_table1.PAPER_CHOSEN == paper_table1.PaperCell(0.6, "log2", 1.0, 98.6, 0.04, 46.1)
