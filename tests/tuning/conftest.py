"""Shared fixtures for the tune and train tests: a tiny synthetic offline dataset
with the columns of data/processed/offline.parquet, and the stage params."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import yaml

from contactguard.config import MlflowConfig
from contactguard.learners.config import ModelConfig
from contactguard.tuning.config import CVConfig, TuneConfig
from contactguard.tuning.data import OfflineData, from_frame
from contactguard.tuning.synthetic import make_offline

ROOT = Path(__file__).resolve().parents[2]


@dataclass
class StageParams:
    seed: int
    mlflow: MlflowConfig
    cv: CVConfig
    model: ModelConfig
    tune: TuneConfig


def tiny_tune(**overrides: Any) -> TuneConfig:
    """conf/tune/default.yaml with a grid small enough for a unit test."""
    base = yaml.safe_load((ROOT / "conf/tune/default.yaml").read_text())
    base |= {
        "max_rows": 900,
        "stage1": {"n_estimators": [8, 16], "max_depth": [2]},
        "stage2": {"learning_rate": [0.3, 1.0], "max_features": ["all", "log2"], "subsample": [1.0]},
        "curves": {"enabled": True, "learning_rates": [1.0, 0.3], "subsamples": [1.0, 0.5]},
    }
    return TuneConfig.model_validate(base | overrides)


def stage_params(libraries: list[str] | None = None, **tune_overrides: Any) -> StageParams:
    cv = yaml.safe_load((ROOT / "conf/cv/default.yaml").read_text())
    model = yaml.safe_load((ROOT / "conf/model/all.yaml").read_text())
    if libraries:
        model["libraries"] = libraries
    # one thread per fit: tiny fits are slower with more, and the cores are shared
    model["n_threads"] = 1
    return StageParams(
        seed=42,
        mlflow=MlflowConfig(experiment="contactguard-test", registered_model="contactguard-test"),
        cv=CVConfig.model_validate(cv),
        model=ModelConfig.model_validate(model),
        tune=tiny_tune(**tune_overrides),
    )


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
