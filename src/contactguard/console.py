"""What the command line shows: Rich tables in one compact style, one-line
progress of long steps, and the libraries' own chatter kept down."""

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


def progress(message: str) -> None:
    """One line saying how a long step is getting on (a simulated session
    written, a search stage done), on stderr and flushed at once, so that it
    shows as it happens under ``dvc repro`` too, where no bar is drawn."""
    print(message, file=sys.stderr, flush=True)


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
