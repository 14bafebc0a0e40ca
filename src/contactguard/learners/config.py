"""Which learning libraries to compare and their shared knobs (group ``model``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from contactguard.learners import LIBRARIES
from contactguard.section import Section

# the names come from the learner registry: a new learner module is a new name
Library = Literal[LIBRARIES]  # type: ignore[valid-type]


class RegressionConfig(Section):
    """Location (mm) and force (N) regressors trained beside each classifier
    (training.regression): a small grid searched by grouped CV on the offline
    contact samples, then fitted on all of them."""

    enabled: bool = True
    n_estimators: list[int] = Field(default_factory=lambda: [150], min_length=1)
    max_depth: list[int] = Field(default_factory=lambda: [3, 5], min_length=1)
    learning_rate: list[float] = Field(default_factory=lambda: [0.2], min_length=1)
    # the grid's fits use a seeded random subset of at most this many contact rows
    max_rows: int | None = Field(default=4000, ge=100)
    # and the final fit at most this many (null: every contact row): sklearn's
    # GBM takes ~3 s per 1000 rows for 150 trees of depth 5 on one loaded core
    fit_max_rows: int | None = Field(default=10000, ge=100)
    # GroupKFold over placements (0: leave one placement out)
    group_folds: int = Field(default=3, ge=0)
    # the out-of-fold error statistic configurations are compared by (mm, N)
    select_by: Literal["mean_abs", "median_abs", "p90_abs"] = "mean_abs"
    # one_se: the simplest configuration (a baseline alone, then fewer trees x
    # depth) whose per-fold error exceeds the smallest one's by no more than one
    # standard error of their paired fold differences (the one-standard-error
    # rule; docs/training.md); min: the smallest
    select_rule: Literal["min", "one_se"] = "one_se"
    # kinds: before the rule, a configuration with trees stays a candidate only
    # if, fitted on all but one kind of offline contact (obstacle placements,
    # stylus: evaluation.evaluate.session_kind) and scored on that kind, its
    # select_by error is no larger than the baseline alone's, for every kind
    # (the grouped folds hold one kind's places out, never a kind; trees they
    # keep did not carry to new materials, docs/training.md); none: no such check
    transfer_check: Literal["none", "kinds"] = "kinds"
    # sqrt: the force regressor fits the square root of the force and gives back
    # the square of its clipped sum (errors that grow with the force; chosen out
    # of fold, docs/training.md); none: the force itself
    force_transform: Literal["none", "sqrt"] = "sqrt"
    # residual_profile: the location regressor's trees correct a ridge-fitted
    # polynomial of the cable residuals' profile along their direction
    # (learners.baseline; where the inputs have no cable residuals, none; chosen
    # out of fold, docs/training.md); none: the trees fit the location itself
    location_baseline: Literal["none", "residual_profile"] = "residual_profile"
    baseline_degree: int = Field(default=3, ge=1, le=3)
    baseline_alpha: float = Field(default=1.0, gt=0)
    # sqrt_magnitude: the location baseline's ridge fit weighs each contact row by
    # the square root of its residuals' magnitude (a graze's profile is mostly
    # noise; chosen out of fold, docs/training.md); none: every row alike
    baseline_weight: Literal["none", "sqrt_magnitude"] = "sqrt_magnitude"
    # residual_magnitude: the force regressor's trees correct the cable
    # residuals' magnitude (to the power 0.5 with force_transform: sqrt) times a
    # ridge-fitted polynomial of their profile (learners.baseline; chosen out of
    # fold, docs/training.md); none: the trees fit the force itself
    force_baseline: Literal["none", "residual_magnitude"] = "residual_magnitude"
    force_baseline_degree: int = Field(default=2, ge=1, le=3)
    # labels: the location is clipped to the span of the vision labels it was
    # fitted on (natively, in model.onnx and in the runner): a cubic of the
    # profile outside the profiles it was fitted on gives places far off the
    # body (learners.regressor; chosen out of fold, docs/training.md); none: unclipped
    location_clip: Literal["none", "labels"] = "labels"


class ModelConfig(Section):
    libraries: list[Library] = Field(min_length=1)
    n_threads: int = Field(ge=1)
    # train: the hysteresis thresholds come from out-of-fold (grouped)
    # probabilities on a seeded random subset of at most this many rows
    # (null: every row); the final model always fits on every row
    oof_max_rows: int | None = Field(default=None, ge=100)
    # the hysteresis "on" threshold: this one when its out-of-fold Youden's J
    # is within threshold_j_tolerance of the best, else the nearest threshold
    # that is (decision.choose_thresholds); "off" = on - threshold_gap
    threshold_prefer_on: float = Field(default=0.6, gt=0, lt=1)
    threshold_j_tolerance: float = Field(default=0.01, ge=0, le=1)
    threshold_gap: float = Field(default=0.2, gt=0, lt=1)
    # how "on" is chosen from the out-of-fold probabilities (training.thresholds):
    # "events", the lowest "on" whose out-of-fold false alarms per minute of free
    # motion (against the vision labels) stay within threshold_max_false_alarms_per_min
    # in every kind of offline session (placements, stylus, free sweeps);
    # "roc", Youden's J as above
    threshold_rule: Literal["events", "roc"] = "events"
    threshold_max_false_alarms_per_min: float = Field(default=0.5, gt=0)
    # contact location and force regressors, in the same model folder
    regression: RegressionConfig = RegressionConfig()
