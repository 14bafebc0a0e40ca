"""What tuning and training read of ``params.yaml``."""

from __future__ import annotations

from typing import Protocol

from contactguard.errors import ConfigError
from contactguard.evaluation.config import EvaluateConfig
from contactguard.learners.config import ModelConfig
from contactguard.tracking.config import MlflowConfig
from contactguard.tuning.config import CVConfig, TuneConfig


class StageParams(Protocol):
    """The sections of ``params.yaml`` that tune and train read (``Params`` has them)."""

    seed: int
    mlflow: MlflowConfig
    cv: CVConfig
    model: ModelConfig
    tune: TuneConfig
    evaluate: EvaluateConfig  # train: the events and sample threshold of the out-of-fold figures


def check_library(params: StageParams, library: str) -> None:
    if library not in params.model.libraries:
        raise ConfigError(f"library {library!r} is not in model.libraries ({', '.join(params.model.libraries)})")
