"""Fixtures for the tuning tests and the tune/train stage tests (registered for
every test by tests/conftest.py): a tiny synthetic offline dataset with the
columns of data/processed/offline.parquet, and an empty project with its own
MLflow store."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from contactguard.tuning.data import OfflineData, from_frame
from support.tuning import make_offline


@pytest.fixture(scope="session")
def offline_frame() -> tuple[pd.DataFrame, dict[str, Any]]:
    """4 placements x 4 s at 100 Hz: 1600 rows, about a quarter in collision."""
    return make_offline(n_placements=4, duration_s=4.0, seed=3)


@pytest.fixture(scope="session")
def offline(offline_frame: tuple[pd.DataFrame, dict[str, Any]]) -> OfflineData:
    df, spec = offline_frame
    return from_frame(df, spec, "synthetic", data_hash="synthetic")


@pytest.fixture(scope="session")
def migrated_mlflow_db(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """An MLflow sqlite store created (and migrated) once per session: creating
    one takes seconds, copying it milliseconds."""
    from mlflow.tracking import MlflowClient

    db = tmp_path_factory.mktemp("mlflow-template") / "mlflow.db"
    MlflowClient(tracking_uri=f"sqlite:///{db}").search_experiments()
    return db


@pytest.fixture()
def project(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, migrated_mlflow_db: Path) -> Path:
    """An empty project root as the current directory, with its own MLflow store."""
    import shutil

    shutil.copy(migrated_mlflow_db, tmp_path / "mlflow.db")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path / 'mlflow.db'}")
    return tmp_path
