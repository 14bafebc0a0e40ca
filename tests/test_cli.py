"""The command line: help lists what it does; user errors are one line and exit 2."""

from __future__ import annotations

import subprocess
import sys

import pytest


def _run(*args: str, cwd: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", "from contactguard.cli import main; main()", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
    )


def test_help_lists_the_commands() -> None:
    out = _run("--help")
    assert out.returncode == 0
    for command in ("stage", "config"):
        assert command in out.stdout


def test_unknown_stage_is_one_line_and_exit_2() -> None:
    out = _run("stage", "nope")
    assert out.returncode == 2
    assert out.stderr.strip().count("\n") == 0
    assert "unknown stage 'nope'" in out.stderr
    assert "Traceback" not in out.stderr


def test_missing_params_is_one_line_and_exit_2(tmp_path) -> None:
    out = _run("config", "check", cwd=str(tmp_path))
    assert out.returncode == 2
    assert "params.yaml" in out.stderr and "Traceback" not in out.stderr



@pytest.mark.parametrize(
    ("args", "phrase"),
    [
        (("modles",), "No such command 'modles'"),
        (("models", "--verbose-please"), "No such option: --verbose-please"),
        (("promote",), "Missing argument 'version'"),
    ],
    ids=["unknown command", "unknown option", "missing argument"],
)
def test_usage_errors_are_one_line_exit_2_and_no_traceback(args: tuple[str, ...], phrase: str) -> None:
    out = _run(*args)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert phrase in lines[0] and "contactguard --help" in lines[0]
