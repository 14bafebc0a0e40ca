"""Cross-validation (group ``cv``) and hyper-parameter search (group ``tune``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from contactguard.section import Section

MaxFeatures = Literal["all", "log2"]


class CVConfig(Section):
    """Two cross-validations are run for every configuration: shuffled k-fold
    (the paper's) and grouped by placement (a new place, the honest one);
    ``select_by`` says which one chooses."""

    k: int = Field(ge=2)
    shuffle: bool = True
    select_by: Literal["grouped", "kfold"] = "grouped"
    # grouped folds: 0 = leave one placement out (one fold per placement),
    # n >= 2 = GroupKFold with n folds
    group_folds: int = Field(default=0, ge=0)

    @model_validator(mode="after")
    def _group_folds_not_one(self) -> CVConfig:
        if self.group_folds == 1:
            raise ValueError("group_folds must be 0 (leave one placement out) or >= 2")
        return self


class Stage1Grid(Section):
    """The paper's first search: boosting iterations x depth, other knobs fixed."""

    n_estimators: list[int] = Field(min_length=1)
    max_depth: list[int] = Field(min_length=1)
    learning_rate: float = Field(default=0.1, gt=0)
    max_features: MaxFeatures = "all"
    subsample: float = Field(default=1.0, gt=0, le=1)


class Stage2Grid(Section):
    """The paper's Table 1: at the chosen iterations and depth."""

    learning_rate: list[float] = Field(min_length=1)
    max_features: list[MaxFeatures] = Field(min_length=1)
    subsample: list[float] = Field(min_length=1)


class CurvesConfig(Section):
    """Held-out log-loss against boosting iteration (the paper's Fig. 3)."""

    enabled: bool = True
    learning_rates: list[float] = Field(min_length=1)
    subsamples: list[float] = Field(min_length=1)
    # null: the chosen configuration's number of iterations
    n_estimators: int | None = Field(default=None, ge=1)


class TuneConfig(Section):
    backend: Literal["local", "dask"] = "local"
    # empty: start a LocalCluster of dask_workers workers for the stage
    dask_address: str = ""
    dask_workers: int = Field(default=2, ge=1)
    # fits at once with backend local (threads: the libraries release the GIL while
    # they build trees); also train's out-of-fold folds. 2 on the 2-core machine:
    # the tune and train stages take about half the time of one after another
    local_workers: int = Field(default=2, ge=1)
    # null: tune on every offline row; else on a seeded random subset this large
    max_rows: int | None = Field(default=None, ge=100)
    stage1: Stage1Grid
    stage2: Stage2Grid
    curves: CurvesConfig
