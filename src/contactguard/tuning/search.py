"""The paper's two-stage grid search, scored by both cross-validations.

Stage 1: ``n_estimators`` x ``max_depth`` with the other knobs fixed; stage 2
(the paper's Table 1): ``learning_rate`` x ``max_features`` x ``subsample`` at
the pair stage 1 chose. The choice rule is the paper's: the highest mean
accuracy, then the lowest standard deviation (means are compared to 1e-4,
i.e. 0.01 percentage point, a tenth of the paper's table's resolution; then
grid order, never timing, so that a rerun chooses the same).

Every (configuration, cross-validation, fold) fit is one independent task, so
the fits run one after another here (``LocalExecutor``) or on a Dask cluster
(``DaskExecutor``, see :mod:`contactguard.tuning.backends`) with the same
seeds and so the same scores.
"""

from __future__ import annotations

import itertools
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from contactguard.learners import build
from contactguard.learners.base import Knobs
from contactguard.tuning.config import Stage1Grid, Stage2Grid
from contactguard.tuning.cv import KINDS, Folds

# progress of a long run, one line each (the contactguard command shows INFO)
log = logging.getLogger("contactguard.tuning")

MEAN_DECIMALS = 4


@dataclass(frozen=True)
class FitTask:
    """One fit: a configuration of a library on one fold of one cross-validation."""

    library: str
    knobs: Knobs
    kind: str
    fold: int
    seed: int
    n_threads: int


@dataclass(frozen=True)
class FoldScore:
    accuracy: float
    log_loss: float
    fit_time_s: float
    n_train: int
    n_test: int


def fit_and_score(
    library: str,
    knobs: Knobs,
    seed: int,
    n_threads: int,
    X: np.ndarray,
    y: np.ndarray,
    train_idx: np.ndarray,
    test_idx: np.ndarray,
) -> FoldScore:
    """Fit on ``train_idx``, score on ``test_idx`` (accuracy at P >= 0.5)."""
    from sklearn.metrics import log_loss

    learner = build(library, knobs, seed=seed, n_threads=n_threads)
    t0 = time.perf_counter()
    learner.fit(X[train_idx], y[train_idx])
    fit_time = time.perf_counter() - t0
    p = learner.predict_proba(X[test_idx])
    yt = y[test_idx]
    acc = float(np.mean((p >= 0.5).astype(int) == yt))
    ll = float(log_loss(yt, np.clip(p, 1e-15, 1 - 1e-15), labels=[0, 1]))
    return FoldScore(acc, ll, fit_time, int(len(train_idx)), int(len(test_idx)))


class Executor(Protocol):
    def run(self, tasks: Sequence[FitTask]) -> list[FoldScore]:
        """Scores of ``tasks``, in their order."""
        ...


class LocalExecutor:
    """Fits in this process, ``workers`` at a time (threads; results in task order)."""

    def __init__(self, X: np.ndarray, y: np.ndarray, folds: dict[str, Folds], workers: int = 1) -> None:
        self.X, self.y, self.folds, self.workers = X, y, folds, workers

    def run(self, tasks: Sequence[FitTask]) -> list[FoldScore]:
        from joblib import Parallel, delayed

        def one(t: FitTask) -> FoldScore:
            tr, te = self.folds[t.kind].splits[t.fold]
            return fit_and_score(t.library, t.knobs, t.seed, t.n_threads, self.X, self.y, tr, te)

        if self.workers <= 1:
            return [one(t) for t in tasks]
        return list(Parallel(n_jobs=self.workers, prefer="threads")(delayed(one)(t) for t in tasks))


@dataclass
class CvScores:
    folds: list[float]
    log_loss: list[float]
    held_out: list[str]

    @property
    def mean(self) -> float:
        return float(np.mean(self.folds))

    @property
    def std(self) -> float:
        # population std over folds, as sklearn's cv_results_ reports it
        return float(np.std(self.folds))

    def to_dict(self) -> dict[str, Any]:
        return {
            "mean": self.mean,
            "std": self.std,
            "folds": self.folds,
            "log_loss": float(np.mean(self.log_loss)),
            "held_out": self.held_out,
        }


@dataclass
class ConfigResult:
    stage: int
    knobs: Knobs
    scores: dict[str, CvScores]
    fit_times_s: list[float] = field(default_factory=list)

    @property
    def fit_time_s(self) -> float:
        """Mean fit time of one fold (the paper's "training time")."""
        return float(np.mean(self.fit_times_s))

    @property
    def cv_time_s(self) -> float:
        return float(np.sum(self.fit_times_s))

    def to_dict(self) -> dict[str, Any]:
        return {
            "stage": self.stage,
            "params": self.knobs.to_dict(),
            **{kind: s.to_dict() for kind, s in self.scores.items()},
            "fit_time_s": self.fit_time_s,
            "cv_time_s": self.cv_time_s,
        }


def evaluate(
    library: str,
    configs: Sequence[Knobs],
    folds: dict[str, Folds],
    executor: Executor,
    seed: int,
    n_threads: int,
    stage: int,
    kinds: Sequence[str] = KINDS,
) -> list[ConfigResult]:
    """Score every configuration on every fold of every cross-validation in ``kinds``."""
    tasks = [
        FitTask(library, knobs, kind, i, seed, n_threads)
        for knobs in configs
        for kind in kinds
        for i in range(len(folds[kind]))
    ]
    scores = iter(executor.run(tasks))
    results = []
    for knobs in configs:
        per_kind: dict[str, CvScores] = {}
        times: list[float] = []
        for kind in kinds:
            fs = [next(scores) for _ in range(len(folds[kind]))]
            per_kind[kind] = CvScores([s.accuracy for s in fs], [s.log_loss for s in fs], list(folds[kind].held_out))
            times += [s.fit_time_s for s in fs]
        results.append(ConfigResult(stage, knobs, per_kind, times))
    return results


def choose(results: Sequence[ConfigResult], select_by: str) -> ConfigResult:
    """The paper's rule: highest mean accuracy, then lowest std (then the first in the grid)."""
    if not results:
        raise ValueError("no configurations to choose from")

    def key(item: tuple[int, ConfigResult]) -> tuple[float, float, int]:
        i, r = item
        s = r.scores[select_by]
        return (-round(s.mean, MEAN_DECIMALS), round(s.std, MEAN_DECIMALS + 2), i)

    return min(enumerate(results), key=key)[1]


def stage1_configs(grid: Stage1Grid) -> list[Knobs]:
    return [
        Knobs(n, d, grid.learning_rate, grid.max_features, grid.subsample)
        for n, d in itertools.product(grid.n_estimators, grid.max_depth)
    ]


def stage2_configs(grid: Stage2Grid, n_estimators: int, max_depth: int) -> list[Knobs]:
    # the paper's Table 1 order: learning rate, then max features, then subsample
    return [
        Knobs(n_estimators, max_depth, lr, mf, ss)
        for lr, mf, ss in itertools.product(grid.learning_rate, grid.max_features, grid.subsample)
    ]


@dataclass
class SearchResult:
    library: str
    select_by: str
    stage1: list[ConfigResult]
    stage2: list[ConfigResult]
    chosen: ConfigResult
    wall_time_s: float


def two_stage_search(
    library: str,
    folds: dict[str, Folds],
    executor: Executor,
    stage1: Stage1Grid,
    stage2: Stage2Grid,
    select_by: str,
    seed: int,
    n_threads: int,
    on_result: Callable[[ConfigResult], None] | None = None,
) -> SearchResult:
    """Run both stages; the chosen configuration is stage 2's best (the paper's Table 1)."""
    t0 = time.perf_counter()
    n_folds = sum(len(folds[kind]) for kind in KINDS)

    def run_stage(stage: int, configs: list[Knobs]) -> tuple[list[ConfigResult], ConfigResult]:
        t = time.perf_counter()
        log.info("tune %s: stage %d of 2, %d configuration(s) x %d folds = %d fits", library, stage, len(configs), n_folds, len(configs) * n_folds)
        results = evaluate(library, configs, folds, executor, seed, n_threads, stage=stage)
        best = choose(results, select_by)
        log.info(
            "tune %s: stage %d done in %.0f s; best %s, %s %.2f %%",
            library, stage, time.perf_counter() - t, best.knobs.label(), select_by, 100 * best.scores[select_by].mean,
        )
        return results, best

    s1, best1 = run_stage(1, stage1_configs(stage1))
    s2, _ = run_stage(2, stage2_configs(stage2, best1.knobs.n_estimators, best1.knobs.max_depth))
    if on_result is not None:
        for r in (*s1, *s2):
            on_result(r)
    return SearchResult(library, select_by, s1, s2, choose(s2, select_by), time.perf_counter() - t0)
