"""Rich tables for the command line, in one compact style."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any


def compact_table(title: str, columns: Iterable[tuple[str, bool]]) -> Any:
    """A table with a rule under the header and no edges or padding, so that
    it fits 80 columns; ``columns`` are (header, right-aligned), never wrapped."""
    from rich import box
    from rich.table import Table

    table = Table(title=title, title_justify="left", box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, padding=(0, 0))
    for col, right in columns:
        table.add_column(col, justify="right" if right else "left", no_wrap=True)
    return table
