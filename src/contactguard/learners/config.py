"""Which learning libraries to compare and their shared knobs (group ``model``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from contactguard.section import Section

Library = Literal["sklearn_gbm", "sklearn_hist", "xgboost", "lightgbm"]


class ModelConfig(Section):
    libraries: list[Library] = Field(min_length=1)
    n_threads: int = Field(ge=1)
    # train: the hysteresis thresholds come from out-of-fold (grouped)
    # probabilities on a seeded random subset of at most this many rows
    # (null: every row); the final model always fits on every row
    oof_max_rows: int | None = Field(default=None, ge=100)
