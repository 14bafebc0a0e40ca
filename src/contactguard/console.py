"""What the command line shows: Rich tables in one compact style, the
library's log lines (progress of long steps, repairs) plain on stderr, and
other libraries' chatter kept down."""

from __future__ import annotations

import logging
import os
import sys
from collections.abc import Iterable
from typing import Any

# MLflow's settings for a quiet command line (mlflow.environment_variables):
# no tqdm bar for each artifact download (the runner loads the champion at
# every start) or upload, and its loggers at WARNING (their INFO lines are
# about MLflow's own workings). A user's own value of either wins.
MLFLOW_QUIET_ENV = {
    "MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR": "false",
    "MLFLOW_LOGGING_LEVEL": "WARNING",
}


def compact_table(title: str, columns: Iterable[tuple[str, bool]]) -> Any:
    """A table with a rule under the header and no edges or padding, so that
    it fits 80 columns; ``columns`` are (header, right-aligned), never wrapped."""
    from rich import box
    from rich.table import Table

    table = Table(title=title, title_justify="left", box=box.SIMPLE_HEAD, show_edge=False, pad_edge=False, padding=(0, 0))
    for col, right in columns:
        table.add_column(col, justify="right" if right else "left", no_wrap=True)
    return table


LOG_LEVEL_ENV = "CONTACTGUARD_LOG_LEVEL"


class _PlainFormatter(logging.Formatter):
    """The message alone; ``warning: `` or ``error: `` before one of those levels."""

    def format(self, record: logging.LogRecord) -> str:
        text = record.getMessage()
        if record.levelno >= logging.WARNING:
            return f"{record.levelname.lower()}: {text}"
        return text


def configure_logging(stream: Any = None) -> None:
    """Show the ``contactguard`` loggers on stderr, one plain line each.

    The library says how a long step is getting on at INFO (the simulator per
    session, the search per stage) and what it repaired at WARNING; the
    ``contactguard`` command calls this once. ``CONTACTGUARD_LOG_LEVEL=DEBUG``
    also shows the detail (each session's lost peaks held at ingest),
    ``WARNING`` only what went wrong.
    """
    logger = logging.getLogger("contactguard")
    if any(getattr(h, "_contactguard", False) for h in logger.handlers):
        return
    handler = logging.StreamHandler(stream or sys.stderr)
    handler.setFormatter(_PlainFormatter())
    handler._contactguard = True  # type: ignore[attr-defined]
    logger.addHandler(handler)
    level = os.environ.get(LOG_LEVEL_ENV, "INFO").upper()
    logger.setLevel(level if level in logging.getLevelNamesMapping() else "INFO")


def quiet_libraries() -> None:
    """Keep MLflow's progress bars and INFO chatter off the command line.

    Called by the ``contactguard`` command before anything imports mlflow
    (MLflow reads ``MLFLOW_LOGGING_LEVEL`` when it is imported); the
    environment also reaches the processes it starts. Set either variable
    yourself to see MLflow's own output again.
    """
    for key, value in MLFLOW_QUIET_ENV.items():
        os.environ.setdefault(key, value)
    level = os.environ["MLFLOW_LOGGING_LEVEL"].upper()
    if "mlflow" in sys.modules and level in logging.getLevelNamesMapping():
        logging.getLogger("mlflow").setLevel(level)
