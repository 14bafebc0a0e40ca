"""Learning curves as in the paper's Fig. 3: held-out log-loss against boosting
iteration, for learning rates x subsamples, other knobs as chosen."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from contactguard.learners import build
from contactguard.learners.base import Knobs
from contactguard.tuning.config import CurvesConfig


def series_name(learning_rate: float, subsample: float) -> str:
    return f"lr{learning_rate:g}_ss{subsample:g}"


def learning_curves(
    library: str,
    X: np.ndarray,
    y: np.ndarray,
    split: tuple[np.ndarray, np.ndarray],
    base: Knobs,
    cfg: CurvesConfig,
    seed: int,
    n_threads: int,
) -> pd.DataFrame:
    """Wide table: ``iteration`` (1-based), one log-loss column per series."""
    from sklearn.metrics import log_loss

    tr, te = split
    n_iter = cfg.n_estimators or base.n_estimators
    columns: dict[str, Any] = {"iteration": np.arange(1, n_iter + 1)}
    for ss in cfg.subsamples:
        for lr in cfg.learning_rates:
            learner = build(library, base.replace(n_estimators=n_iter, learning_rate=lr, subsample=ss), seed, n_threads)
            learner.fit(X[tr], y[tr])
            losses = [
                float(log_loss(y[te], np.clip(p, 1e-15, 1 - 1e-15), labels=[0, 1]))
                for p in learner.staged_predict_proba(X[te])
            ]
            columns[series_name(lr, ss)] = losses
    return pd.DataFrame(columns)


# the step metrics' names: "<METRIC_PREFIX>/<series>"; MLflow's charts put one
# section per prefix, so the curves of every tune run sit together
METRIC_PREFIX = "held_out_log_loss"
_BATCH = 1000  # MLflow's log_batch takes at most 1000 metrics a call


def log_step_metrics(curves: pd.DataFrame, run_id: str | None = None) -> int:
    """Log each series as a step metric (step = boosting iteration) on ``run_id``
    (default: the active run), so MLflow's own charts draw and compare the
    curves across runs; return how many points were logged."""
    import time

    import mlflow
    from mlflow.entities import Metric

    run_id = run_id or mlflow.active_run().info.run_id
    now = int(time.time() * 1000)
    points = [
        Metric(f"{METRIC_PREFIX}/{name}", float(loss), now, int(step))
        for name in curves.columns
        if name != "iteration"
        for step, loss in zip(curves["iteration"], curves[name], strict=True)
        if np.isfinite(loss)
    ]
    client = mlflow.MlflowClient()
    for i in range(0, len(points), _BATCH):
        client.log_batch(run_id, metrics=points[i : i + _BATCH], synchronous=True)
    return len(points)


def figure(curves: pd.DataFrame, library: str, cfg: CurvesConfig, held_out: str) -> Any:
    """Two panels like Fig. 3: without subsampling (shrinkage) and with it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(cfg.subsamples), figsize=(5 * len(cfg.subsamples), 3.6), sharey=True, squeeze=False)
    for ax, ss in zip(axes[0], cfg.subsamples, strict=True):
        for lr in cfg.learning_rates:
            ax.plot(curves["iteration"], curves[series_name(lr, ss)], label=f"learning rate {lr:g}")
        ax.set_title(f"{library}: subsample {ss:g}")
        ax.set_xlabel("boosting iteration")
        ax.set_yscale("log")  # a diverging curve (large steps on a new place) would flatten the rest
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(f"held-out log-loss ({held_out})")
    axes[0][-1].legend(fontsize=8)
    fig.tight_layout()
    return fig
