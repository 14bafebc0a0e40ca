"""What the command line shows besides the results: the library's log lines,
plain on stderr, and MLflow's bars and INFO chatter kept off."""

from __future__ import annotations

import logging
import subprocess
import sys

import pytest



def _logged(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    """Run ``code`` after the contactguard command's set-up of the console."""
    import os

    setup = "from contactguard.console import configure_logging, quiet_libraries; quiet_libraries(); configure_logging()\n"
    clean = {k: v for k, v in os.environ.items() if not k.startswith(("MLFLOW_ENABLE_ARTIFACTS", "MLFLOW_LOGGING", "CONTACTGUARD_LOG"))}
    return subprocess.run([sys.executable, "-c", setup + code], capture_output=True, text=True, timeout=60, env=clean | env)


def test_progress_is_a_plain_line_and_a_warning_says_so() -> None:
    out = _logged(
        "import logging; log = logging.getLogger('contactguard.rig')\n"
        "log.info('simulate: 1/2 sessions'); log.warning('repaired: x.mcap: truncated'); log.debug('detail')"
    )
    assert out.stderr.splitlines() == ["simulate: 1/2 sessions", "warning: repaired: x.mcap: truncated"]


def test_the_detail_shows_at_debug_and_only_problems_at_warning() -> None:
    code = "import logging; log = logging.getLogger('contactguard.recordings'); log.info('progress'); log.debug('detail')"
    assert _logged(code, CONTACTGUARD_LOG_LEVEL="DEBUG").stderr.splitlines() == ["progress", "detail"]
    assert _logged(code, CONTACTGUARD_LOG_LEVEL="WARNING").stderr == ""


def test_mlflow_shows_no_artifact_bar_and_no_info_lines_unless_asked() -> None:
    code = (
        "import logging, mlflow\n"
        "from mlflow.environment_variables import MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR as bar\n"
        "print(bar.get(), logging.getLevelName(logging.getLogger('mlflow').getEffectiveLevel()))"
    )
    assert _logged(code).stdout.split() == ["False", "WARNING"]
    # a user's own setting wins
    assert _logged(code, MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR="true", MLFLOW_LOGGING_LEVEL="INFO").stdout.split() == ["True", "INFO"]


def test_the_handler_is_added_once(monkeypatch: pytest.MonkeyPatch) -> None:
    from contactguard.console import configure_logging

    logger = logging.getLogger("contactguard")
    monkeypatch.setattr(logger, "handlers", [])
    monkeypatch.setattr(logger, "level", logger.level)
    configure_logging()
    configure_logging()
    assert len(logger.handlers) == 1
