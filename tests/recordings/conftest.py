"""Synthetic sessions and recordings for the recordings tests (no simulator needed)."""

from __future__ import annotations

from pathlib import Path

import pytest

from contactguard.recordings.session import Session
from support.recordings import synthetic_session


@pytest.fixture(scope="session")
def session() -> Session:
    """Two seconds: 200 FBG samples, 60 small PNG frames, motors, ground truth."""
    return synthetic_session("s0")


@pytest.fixture(scope="session")
def big_frames_mcap(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An MCAP file of several 1 MiB chunks (large noisy frames), for truncation."""
    from contactguard.recordings import mcap_io

    path = tmp_path_factory.mktemp("big") / "big.mcap"
    mcap_io.write_session(synthetic_session("big", duration_s=1.0, image_size=(320, 240)), path)
    return path
