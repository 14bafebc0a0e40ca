"""Parameters for the tuning tests (a module of its own, not conftest, so that
test files can import it whatever other conftest modules pytest loaded first)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from contactguard.tracking.config import MlflowConfig
from contactguard.evaluation.config import EvaluateConfig
from contactguard.learners.config import ModelConfig
from contactguard.tuning.config import CVConfig, TuneConfig

ROOT = Path(__file__).resolve().parents[2]


@dataclass
class StageParams:
    seed: int
    mlflow: MlflowConfig
    cv: CVConfig
    model: ModelConfig
    tune: TuneConfig
    evaluate: EvaluateConfig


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
        evaluate=EvaluateConfig.model_validate(yaml.safe_load((ROOT / "conf/evaluate/default.yaml").read_text())),
    )
