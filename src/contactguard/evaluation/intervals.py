"""95 % intervals of the headline figures, computed from the data.

- shares of events (missed, detected): Wilson score interval of k of n;
- false alarms per minute: exact (Garwood) Poisson interval of the count,
  divided by the minutes of free motion;
- latency median and p95: percentile bootstrap over the detected events;
- balanced accuracy: percentile bootstrap over sessions (a session is the
  unit that is independent; samples 1 ms apart are not). With fewer than
  two sessions there is nothing to resample and the interval is left out.

Everything here is pure; a bootstrap draws from ``numpy.random.default_rng(seed)``
so a report is the same on every run. An interval is a ``[lo, hi]`` list (JSON).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from scipy import stats

from contactguard.evaluation.config import IntervalsConfig
from contactguard.evaluation.metrics import StreamEvents

LEVEL = 0.95  # the keys say ci95
SUFFIX = "_ci95"

# the figures the gates, the summary, the model card and the registry tags carry with an interval
HEADLINE = ("balanced_accuracy", "missed_share", "false_alarms_per_min", "latency_median_ms", "latency_p95_ms")


def _z(level: float) -> float:
    return float(stats.norm.ppf(0.5 + level / 2))


def wilson(k: int, n: int, level: float = LEVEL) -> list[float]:
    """Wilson score interval of a share of ``k`` successes in ``n`` trials."""
    if n <= 0 or not 0 <= k <= n:
        raise ValueError(f"wilson needs 0 <= k <= n and n > 0, got k={k}, n={n}")
    z = _z(level)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # at k = 0 (or n) the closed form gives the bound up to rounding; the share cannot leave [0, 1]
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return [lo, hi]


def poisson_rate(count: int, exposure: float, level: float = LEVEL) -> list[float]:
    """Exact (Garwood) interval of a Poisson rate: ``count`` events over ``exposure``
    (e.g. minutes of free motion), in events per unit of exposure."""
    if exposure <= 0 or count < 0:
        raise ValueError(f"poisson_rate needs count >= 0 and exposure > 0, got {count}, {exposure}")
    alpha = 1 - level
    lo = 0.0 if count == 0 else float(stats.chi2.ppf(alpha / 2, 2 * count)) / 2
    hi = float(stats.chi2.ppf(1 - alpha / 2, 2 * count + 2)) / 2
    return [lo / exposure, hi / exposure]


def _percentile_interval(values: np.ndarray, level: float) -> list[float] | None:
    ok = values[np.isfinite(values)]
    if ok.size == 0:
        return None
    alpha = 1 - level
    lo, hi = np.percentile(ok, [100 * alpha / 2, 100 * (1 - alpha / 2)])
    return [float(lo), float(hi)]


def bootstrap_percentile(values: Sequence[float], q: float, cfg: IntervalsConfig, level: float = LEVEL) -> list[float] | None:
    """Percentile-bootstrap interval of the ``q``-th percentile (50: median) of
    ``values``, resampling the values; None for fewer than two values."""
    x = np.asarray(values, dtype=float)
    if x.size < 2:
        return None
    rng = np.random.default_rng(cfg.seed)
    idx = rng.integers(0, x.size, size=(cfg.n_resamples, x.size))
    return _percentile_interval(np.percentile(x[idx], q, axis=1), level)


def confusion_counts(y_true: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """``[tp, fn, tn, fp]`` of one session (0/1 arrays), for :func:`bootstrap_balanced_accuracy`."""
    y = np.asarray(y_true).astype(bool)
    d = np.asarray(predicted).astype(bool)
    return np.array([np.sum(y & d), np.sum(y & ~d), np.sum(~y & ~d), np.sum(~y & d)], dtype=np.int64)


def balanced_accuracy_of(counts: np.ndarray) -> np.ndarray:
    """Balanced accuracy (mean of the two recalls) of ``[..., 4]`` counts; NaN where a class is absent."""
    c = np.asarray(counts, dtype=float)
    tp, fn, tn, fp = c[..., 0], c[..., 1], c[..., 2], c[..., 3]
    with np.errstate(invalid="ignore", divide="ignore"):
        return (tp / (tp + fn) + tn / (tn + fp)) / 2


def bootstrap_balanced_accuracy(session_counts: np.ndarray, cfg: IntervalsConfig, level: float = LEVEL) -> list[float] | None:
    """Percentile-bootstrap interval of the pooled balanced accuracy, resampling
    whole sessions (rows of ``[tp, fn, tn, fp]``); None for fewer than two sessions.
    A resample that holds one class only has no balanced accuracy and is skipped."""
    counts = np.asarray(session_counts, dtype=np.int64).reshape(-1, 4)
    if len(counts) < 2:
        return None
    rng = np.random.default_rng(cfg.seed)
    idx = rng.integers(0, len(counts), size=(cfg.n_resamples, len(counts)))
    return _percentile_interval(balanced_accuracy_of(counts[idx].sum(axis=1)), level)


def event_intervals(streams: Iterable[StreamEvents], cfg: IntervalsConfig) -> dict[str, Any]:
    """The intervals of :func:`contactguard.evaluation.metrics.pool`'s figures
    (same streams): ``missed_share_ci95``, ``detected_share_ci95`` (Wilson),
    ``false_alarms_per_min_ci95`` (Garwood), ``latency_median_ms_ci95`` and
    ``latency_p95_ms_ci95``, and where a force was recorded the force at
    detection's (bootstrap over events). A figure pool leaves out
    gets no interval either."""
    streams = list(streams)
    n_events = sum(s.n_events for s in streams)
    n_missed = sum(s.n_missed for s in streams)
    n_false = sum(s.n_false_alarms for s in streams)
    free_min = sum(s.free_motion_s for s in streams) / 60.0
    latencies = [x for s in streams for x in s.latencies_ms]
    out: dict[str, Any] = {}
    if n_events:
        out["missed_share" + SUFFIX] = wilson(n_missed, n_events)
        out["detected_share" + SUFFIX] = wilson(n_events - n_missed, n_events)
    if free_min > 0:
        out["false_alarms_per_min" + SUFFIX] = poisson_rate(n_false, free_min)
    for key, q in (("latency_median_ms", 50.0), ("latency_p95_ms", 95.0)):
        ci = bootstrap_percentile(latencies, q, cfg)
        if ci is not None:
            out[key + SUFFIX] = ci
    forces = [x for s in streams for x in s.detection_force_n]
    for key, q in (("detection_force_median_n", 50.0), ("detection_force_p90_n", 90.0)):
        ci = bootstrap_percentile(forces, q, cfg)
        if ci is not None:
            out[key + SUFFIX] = ci
    return out


def balanced_accuracy_interval(session_counts: Sequence[np.ndarray], cfg: IntervalsConfig) -> dict[str, Any]:
    """``{"balanced_accuracy_ci95": [lo, hi]}`` from per-session counts, or ``{}``
    where it cannot be resampled (fewer than two sessions)."""
    ci = bootstrap_balanced_accuracy(np.asarray(list(session_counts)), cfg) if len(session_counts) else None
    return {} if ci is None else {"balanced_accuracy" + SUFFIX: ci}


def interval(block: Mapping[str, Any], key: str) -> list[float] | None:
    """The ``[lo, hi]`` of ``key`` in a metrics block, or None."""
    ci = block.get(key + SUFFIX)
    if isinstance(ci, (list, tuple)) and len(ci) == 2 and all(isinstance(v, (int, float)) for v in ci):
        return [float(ci[0]), float(ci[1])]
    return None


def with_interval(block: Mapping[str, Any], key: str, fmt: str = ".3g") -> str | None:
    """``"value [lo, hi]"`` (the interval only where measured); None when ``key`` is absent."""
    value = block.get(key)
    if not isinstance(value, (int, float)) or not math.isfinite(value):
        return None
    ci = interval(block, key)
    text = format(value, fmt)
    return text if ci is None else f"{text} [{format(ci[0], fmt)}, {format(ci[1], fmt)}]"


def flat_bounds(block: Mapping[str, Any], keys: Iterable[str], prefix: str = "") -> dict[str, float]:
    """``{prefix + key + "_ci95_lo": lo, ... "_ci95_hi": hi}`` for MLflow metrics (numbers only)."""
    out: dict[str, float] = {}
    for key in keys:
        ci = interval(block, key)
        if ci is not None:
            out[f"{prefix}{key}{SUFFIX}_lo"], out[f"{prefix}{key}{SUFFIX}_hi"] = ci
    return out
