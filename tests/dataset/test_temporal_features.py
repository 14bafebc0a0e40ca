"""Temporal features: the change of each base feature over the last lags, on
device time, per segment; the online window gives the batch numbers bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from contactguard.dataset.config import FeatureSpec, TemporalSpec
from contactguard.dataset.features import compute_stream, feature_names, sample_feature_names
from contactguard.dataset.temporal import TemporalWindow, temporal_deltas

MS = 1_000_000
CHANNELS = [f"f{f}_n{n}" for f in range(3) for n in range(3)]


def _stream(t_ns: np.ndarray, base: np.ndarray, lags_ns: list[int], gap_ns: int, capacity: int = 256) -> np.ndarray:
    out = np.zeros(len(lags_ns) * base.shape[1])
    w = TemporalWindow(base.shape[1], lags_ns, gap_ns, out, capacity=capacity)
    rows = []
    for t, x in zip(t_ns.tolist(), base, strict=True):
        w.update(t, x)
        rows.append(out.copy())
    return np.asarray(rows)


def test_a_lag_means_the_same_time_at_1khz_and_at_100hz() -> None:
    # given a ramp x = t (ms) sampled at 1 kHz and at 100 Hz
    for step_ms in (1, 10):
        t = np.arange(0, 400, step_ms, dtype=np.int64) * MS
        x = (t / MS).astype(np.float64)[:, None]
        d = temporal_deltas(t, x, [20 * MS, 50 * MS], 200 * MS)
        # then, once the stream is older than the lag, the change over 20 ms is 20
        assert np.all(d[t >= 50 * MS] == [20.0, 50.0]), step_ms
        # and at the stream's start the reference is the first sample
        assert d[0].tolist() == [0.0, 0.0]
        assert d[t == 30 * MS, 1].item() == 30.0


def test_a_lost_sample_is_nan_and_skipped_a_long_gap_restarts_a_backward_clock_restarts() -> None:
    t = np.array([0, 10, 20, 30, 40, 300, 310, 320, 100, 110], dtype=np.int64) * MS
    x = np.arange(10, dtype=np.float64)[:, None] * 1.0
    x[3] = np.nan
    d = temporal_deltas(t, x, [20 * MS], 100 * MS)[:, 0]
    assert np.isnan(d[3])
    # at 40 ms the latest valid sample at or before 20 ms is row 2 (row 3 is lost)
    assert d[4] == 4.0 - 2.0
    # 260 ms of silence (> 100 ms) restarts: the reference is the segment's first sample
    assert d[5] == 0.0 and d[6] == 1.0 and d[7] == 2.0
    # the clock going back restarts too
    assert d[8] == 0.0 and d[9] == 1.0
    # dropping the lost row gives the same numbers on the others
    keep = np.arange(10) != 3
    np.testing.assert_array_equal(temporal_deltas(t[keep], x[keep], [20 * MS], 100 * MS)[:, 0], d[keep])


def test_the_online_window_equals_the_batch_function_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    n = 4000
    dt_ns = rng.choice([1 * MS, 1 * MS, 2 * MS, 10 * MS, 37 * MS], n)
    dt_ns[[700, 2100]] = [900 * MS, -5000 * MS]  # a restart on a long gap and on a clock going back
    t = np.cumsum(dt_ns).astype(np.int64)
    base = rng.normal(size=(n, 7)) * 1e3
    base[rng.choice(n, 60, replace=False), rng.integers(0, 7, 60)] = np.nan
    lags = [20 * MS, 50 * MS, 100 * MS]
    batch = temporal_deltas(t, base, lags, 200 * MS)
    # a small buffer that has to grow on the way gives the same
    online = _stream(t, base, lags, 200 * MS, capacity=4)
    np.testing.assert_array_equal(online, batch)  # NaN where NaN, and equal bits elsewhere
    assert np.isfinite(batch).mean() > 0.95


def test_temporal_columns_follow_the_per_sample_ones_and_need_their_base() -> None:
    spec = FeatureSpec(raw=False, shape=True, temporal=TemporalSpec(lags_ms=(20, 50)))
    names = feature_names(spec, CHANNELS)
    per = sample_feature_names(spec, CHANNELS)
    assert names[: len(per)] == per
    assert names[len(per) :] == [f"{b}_d{lag}ms" for lag in (20, 50) for b in per]
    assert spec.temporal.max_gap_ns == 100 * MS
    with pytest.raises(ValidationError, match="bending is false"):
        FeatureSpec(raw=False, shape=True, temporal=TemporalSpec(lags_ms=(20,), of="bending"))
    with pytest.raises(ValidationError, match="distinct, finite and positive"):
        TemporalSpec(lags_ms=(20, 20))
    # off by default: the features are the per-sample ones
    assert feature_names(FeatureSpec(raw=False, shape=True), CHANNELS) == per


def test_bending_deltas_are_the_change_of_the_bending_columns() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(300, dtype=np.int64) * 10 * MS
    w = 1550.0 + rng.normal(scale=0.01, size=(300, 9))
    spec = FeatureSpec(raw=True, bending=True, temporal=TemporalSpec(lags_ms=(50,), of="bending"))
    out = compute_stream(t, w, spec, CHANNELS)
    names = feature_names(spec, CHANNELS)
    bend = [n for n in names if n.endswith("_ppm") and "_bend_" in n and "_d" not in n]
    for b in bend:
        col, d = out[:, names.index(b)], out[:, names.index(f"{b}_d50ms")]
        np.testing.assert_array_equal(d[5:], col[5:] - col[:-5])
