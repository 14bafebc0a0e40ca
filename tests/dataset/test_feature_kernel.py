"""The online feature kernel (one numba call per sample) gives the numpy
reference's numbers: make_row_transform + TemporalWindow, and so align's
batch features, within 1e-9 ppm, NaN where they have NaN, over a long
stream with lost peaks, gaps that restart the window, a clock that goes back
and a buffer that must grow."""

from __future__ import annotations

import numpy as np
import pytest

from contactguard.dataset import kernel as feature_kernel
from contactguard.dataset.config import FeatureSpec
from contactguard.dataset.features import compute_stream, feature_names, make_row_transform, sample_feature_names, temporal_base
from contactguard.dataset.temporal import TemporalWindow
from contactguard.errors import DatasetError

pytestmark = pytest.mark.skipif(not feature_kernel.AVAILABLE, reason="numba not importable: the detector uses the numpy path")

MS = 1_000_000
CHANNELS = [f"f{f}_n{n}" for f in range(3) for n in range(3)]
SPECS = [
    FeatureSpec(raw=False, shape=True, temporal={"lags_ms": [100, 250]}),
    FeatureSpec(raw=False, shape=True, temporal={"lags_ms": [20, 50, 100]}, reference_wavelength_nm=[1530.0 + 2.5 * k for k in range(9)]),
    FeatureSpec(raw=True, differential=True, bending=True, shape=False, temporal={"lags_ms": [30], "of": "bending", "max_gap_ms": 45}),
    FeatureSpec(raw=True, differential=True, bending=True, shape=True),
    FeatureSpec(raw=True),
]


def _random_stream(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """~1 kHz device times with jitter, short drops, long gaps and a clock that
    goes back; wavelengths near their gratings' with ppm-scale strain, some
    samples with a lost peak (NaN), a zero or an inf."""
    rng = np.random.default_rng(seed)
    dt = rng.integers(900_000, 1_100_000, n)
    dt[rng.random(n) < 0.01] = 4 * MS  # a few dropped samples: the segment holds
    dt[rng.choice(n, 6, replace=False)] = 700 * MS  # longer than any max gap: restart
    dt[rng.choice(n, 2, replace=False)] = -50 * MS  # the clock goes back: restart
    t = 10**15 + np.cumsum(dt)
    base = np.asarray([1530.0 + 2.5 * k for k in range(9)])
    strain = np.cumsum(rng.normal(0.0, 20e-6, (n, 9)), axis=0)  # a random walk, ~1e3 ppm
    w = base * (1.0 + strain) + rng.normal(0.0, 1e-4, (n, 9))
    for rows, value in ((rng.choice(n, 60, replace=False), np.nan), (rng.choice(n, 3, replace=False), 0.0), (rng.choice(n, 3, replace=False), np.inf)):
        w[rows, rng.integers(0, 9, rows.size)] = value
    w[rng.choice(n, 5, replace=False)] = np.nan  # every peak lost
    return t.astype(np.int64), w


def _max_abs_diff(a: np.ndarray, b: np.ndarray) -> float:
    """Max |a - b| over the finite entries, once the non-finite ones (NaN,
    and the raw inf of a bad peak) are the same in both."""
    finite = np.isfinite(a)
    assert np.array_equal(finite, np.isfinite(b))
    assert np.array_equal(a[~finite], b[~finite], equal_nan=True)
    return float(np.abs(a[finite] - b[finite]).max())


def _numpy_reference(spec: FeatureSpec, t: np.ndarray, w: np.ndarray) -> np.ndarray:
    row = np.zeros(len(feature_names(spec, CHANNELS)))
    n_sample = len(sample_feature_names(spec, CHANNELS))
    transform = make_row_transform(spec, CHANNELS, row[:n_sample])
    window = base = None
    if spec.temporal.enabled:
        base = row[temporal_base(spec, CHANNELS)]
        window = TemporalWindow(base.size, spec.temporal.lags_ns, spec.temporal.max_gap_ns, row[n_sample:])
    out = np.empty((len(t), row.size))
    for k in range(len(t)):
        transform(w[k])
        if window is not None:
            window.update(int(t[k]), base)
        out[k] = row
    return out


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: "+".join(k for k in ("raw", "differential", "bending", "shape") if getattr(s, k)) + f"-lags{list(s.temporal.lags_ms)}")
def test_the_kernel_equals_the_numpy_path_and_the_batch_on_a_long_stream(spec: FeatureSpec) -> None:
    # given a 20,000-sample stream with lost peaks, restarts and a backward clock
    t, w = _random_stream(20_000, seed=3)
    n_all = len(feature_names(spec, CHANNELS))
    row, x = np.zeros(n_all), np.zeros(n_all, dtype=np.float32)
    # a small buffer, so the 250 ms lag makes it grow mid-stream
    k = feature_kernel.RowKernel(spec, CHANNELS, row, x, capacity=16)
    # when every sample goes through the kernel
    got = np.empty((len(t), n_all))
    for i in range(len(t)):
        k.update(w[i], int(t[i]))
        got[i] = row
        assert np.array_equal(x, row.astype(np.float32), equal_nan=True)
    # then it is the numpy reference's row, NaN where that has NaN ...
    # (the numpy path warns on 0 * -inf inside its dot product for a 0 nm peak; its result is right)
    with np.errstate(invalid="ignore"):
        ref = _numpy_reference(spec, t, w)
        batch = compute_stream(t, w, spec, CHANNELS)
    assert np.isnan(ref).any(axis=1).sum() >= 60  # the lost peaks were exercised
    assert _max_abs_diff(got, ref) <= 1e-9
    # ... and align's batch features of the same stream
    assert _max_abs_diff(got, batch) <= 1e-9
    if spec.temporal.enabled:
        n_sample = len(sample_feature_names(spec, CHANNELS))
        # the stream's start and each restart give zero deltas (the segment's first sample)
        valid = np.isfinite(got[:, n_sample:]).all(axis=1)
        first = np.flatnonzero(valid)[0]
        assert np.all(got[first, n_sample:] == 0.0)
        tv = t[valid]
        restarts = np.flatnonzero((np.diff(tv) > spec.temporal.max_gap_ns) | (np.diff(tv) < 0)) + 1
        assert restarts.size >= 6
        assert np.all(got[np.flatnonzero(valid)[restarts], n_sample:] == 0.0)
        assert np.abs(got[valid, n_sample:]).max() > 0


def test_any_input_buffer_gives_the_same_features() -> None:
    # given the same samples as float64 rows, as strided views, as float32
    # and as read-only or unaligned buffers (the sources' kinds and others)
    spec = SPECS[0]
    t, w = _random_stream(400, seed=7)
    n_all = len(feature_names(spec, CHANNELS))
    wide = np.repeat(w, 2, axis=1)  # every other column is the sample: a strided view
    f32 = w.astype(np.float32)
    results = []
    for kind in ("float64", "strided", "float32", "unaligned", "list"):
        row, x = np.zeros(n_all), np.zeros(n_all, dtype=np.float32)
        k = feature_kernel.RowKernel(spec, CHANNELS, row, x)
        got = np.empty((len(t), n_all))
        for i in range(len(t)):
            if kind == "float64":
                v = w[i]
            elif kind == "strided":
                v = wide[i, ::2]
            elif kind == "float32":
                v = f32[i]
            elif kind == "unaligned":
                v = np.frombuffer(b"\0\0\0\0" + w[i].tobytes(), dtype=np.float64, offset=4)
            else:
                v = w[i].tolist()
            k.update(v, int(t[i]))
            got[i] = row
        results.append(got)
    # then each is the float64 rows' features (float32 samples: their own wavelengths, widened)
    for got in (results[1], results[3], results[4]):
        np.testing.assert_array_equal(got, results[0])
    with np.errstate(invalid="ignore"):
        assert _max_abs_diff(results[2], _numpy_reference(spec, t, f32.astype(np.float64))) <= 1e-9


def test_reset_forgets_the_window_and_bad_input_is_refused() -> None:
    spec = SPECS[0]
    t, w = _random_stream(600, seed=5)
    w = np.where(np.isfinite(w) & (w > 0), w, 1540.0)
    n_all = len(feature_names(spec, CHANNELS))
    row, x = np.zeros(n_all), np.zeros(n_all, dtype=np.float32)
    k = feature_kernel.RowKernel(spec, CHANNELS, row, x)
    for i in range(500):
        k.update(w[i], int(t[i]))
    k.reset()
    k.update(w[500], int(t[499]) + 1)  # close in time, but after reset: a new segment
    assert np.all(row[len(sample_feature_names(spec, CHANNELS)) :] == 0.0)
    with pytest.raises(DatasetError, match="9 channels"):
        k.update(w[0][:8], 0)
    with pytest.raises(DatasetError, match="9 channels"):
        k.update(w[:2], 0)
    with pytest.raises(DatasetError, match="float64 of shape"):
        feature_kernel.RowKernel(spec, CHANNELS, np.zeros(3), x)
