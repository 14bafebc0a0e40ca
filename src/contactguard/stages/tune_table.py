"""``contactguard stage tune_table``: reports/tune/table.md, every tuned library
side by side (from the tune reports of ``model.libraries``)."""

from __future__ import annotations

from contactguard import paths
from contactguard.config import load_params
from contactguard.tuning.report import write_combined_table


def main() -> None:
    params = load_params()
    # by library name, the order the table has always had
    reports = [paths.tune_report(lib) for lib in sorted(params.model.libraries)]
    target = write_combined_table(reports, paths.TUNE_TABLE)
    print(f"wrote {target} ({len(reports)} libraries)")
