"""Per-sample features: the paper's raw wavelengths by default; differential
strain that cancels temperature; the bending vector; fast for one row."""

from __future__ import annotations

import time

import numpy as np
import pytest

from contactguard.dataset.config import FeatureSpec
from contactguard.dataset.features import compute, feature_names, make_transform
from contactguard.errors import DatasetError

CHANNELS = [f"f{f}_n{n}" for f in range(3) for n in range(3)]
BASE = np.array([1535.0 + 4.0 * n + 0.1 * f for f in range(3) for n in range(3)])
ALL = FeatureSpec(raw=True, differential=True, bending=True)


def _wavelengths(kappa: np.ndarray, phi: float, temp_k: float = 0.0, axial: float = 0.0) -> np.ndarray:
    """(C,) wavelengths of a bend of curvature kappa[node] (1/m) in direction phi."""
    out = []
    for f in range(3):
        theta = np.deg2rad(120.0 * f)
        for n in range(3):
            strain = -kappa[n] * 1e-4 * np.cos(theta - phi) + axial
            out.append(BASE[f * 3 + n] * (1 + 0.78 * strain + 6.7e-6 * temp_k))
    return np.array(out)


def test_default_is_the_papers_raw_wavelengths() -> None:
    spec = FeatureSpec()
    w = _wavelengths(np.array([10.0, 5.0, 2.0]), 0.3)
    assert feature_names(spec, CHANNELS) == CHANNELS
    out = make_transform(spec, CHANNELS)(w)
    assert out.shape == (1, 9) and np.array_equal(out[0], w)


def test_differential_and_bending_ignore_temperature_and_axial_strain() -> None:
    kappa = np.array([20.0, 12.0, 4.0])
    t = make_transform(FeatureSpec(raw=False, differential=True, bending=True), CHANNELS)
    cold = t(_wavelengths(kappa, 0.4))
    warm = t(_wavelengths(kappa, 0.4, temp_k=15.0, axial=3e-4))
    # ppm; what is left is second order (bend x temperature); the raw wavelengths
    # move by ~100 ppm here
    assert np.abs(warm - cold).max() < 1.0
    raw_shift = 1e6 * np.abs(_wavelengths(kappa, 0.4, temp_k=15.0, axial=3e-4) / _wavelengths(kappa, 0.4) - 1)
    assert raw_shift.min() > 100.0
    bent_more = t(_wavelengths(2 * kappa, 0.4))
    assert np.abs(bent_more - cold).max() > 100.0


def test_bending_vector_points_along_the_bend() -> None:
    names = feature_names(FeatureSpec(raw=False, bending=True), CHANNELS)
    assert names == ["n0_bend_x_ppm", "n0_bend_y_ppm", "n1_bend_x_ppm", "n1_bend_y_ppm", "n2_bend_x_ppm", "n2_bend_y_ppm"]
    t = make_transform(FeatureSpec(raw=False, bending=True), CHANNELS)
    straight = t(_wavelengths(np.zeros(3), 0.0))
    for phi in (0.0, 1.0, 2.5):
        b = (t(_wavelengths(np.array([20.0, 10.0, 5.0]), phi)) - straight)[0].reshape(3, 2)
        angle = np.arctan2(-b[:, 1], -b[:, 0])  # strain is -kappa d cos(theta - phi)
        assert np.allclose(np.angle(np.exp(1j * (angle - phi))), 0.0, atol=0.02)
        # magnitude: (1 - p_e) kappa d in ppm, node by node
        assert np.allclose(np.hypot(b[:, 0], b[:, 1]), 0.78 * np.array([20.0, 10.0, 5.0]) * 1e-4 * 1e6, rtol=0.02)


def test_a_lost_peak_spoils_only_its_node() -> None:
    w = _wavelengths(np.array([10.0, 5.0, 2.0]), 0.3)
    w[CHANNELS.index("f1_n2")] = np.nan
    out = compute(w, ALL, CHANNELS)[0]
    names = feature_names(ALL, CHANNELS)
    bad = {n for n, v in zip(names, out) if np.isnan(v)}
    assert bad == {"f1_n2", "f0_n2_diff_ppm", "f1_n2_diff_ppm", "f2_n2_diff_ppm", "n2_bend_x_ppm", "n2_bend_y_ppm"}


def test_many_rows_equal_row_by_row_and_spec_round_trips_as_dict() -> None:
    rng = np.random.default_rng(0)
    rows = np.stack([_wavelengths(rng.uniform(-30, 30, 3), rng.uniform(0, 6)) for _ in range(50)])
    batch = make_transform(ALL, CHANNELS)(rows)
    from_dict = make_transform(ALL.model_dump(mode="json"), CHANNELS)
    single = np.vstack([from_dict(r) for r in rows])
    assert batch.shape == (50, len(feature_names(ALL, CHANNELS)))
    assert np.allclose(batch, single, rtol=1e-12, atol=1e-7)


def test_one_row_is_fast_enough_for_a_1khz_runner() -> None:
    t = make_transform(ALL, CHANNELS)
    w = _wavelengths(np.array([10.0, 5.0, 2.0]), 0.3)
    times = []
    for _ in range(2000):
        t0 = time.perf_counter()
        t(w)
        times.append(time.perf_counter() - t0)
    assert np.median(times) < 100e-6  # 10 % of a 1 kHz period, on a loaded machine


def test_bad_input_is_refused_with_the_reason() -> None:
    t = make_transform(FeatureSpec(), CHANNELS)
    with pytest.raises(DatasetError, match="9 channels"):
        t(np.ones(8))
    with pytest.raises(DatasetError, match="'ch1'"):
        make_transform(FeatureSpec(differential=True), ["ch1", "ch2", "ch3"])
    with pytest.raises(DatasetError, match="no features"):
        make_transform(FeatureSpec(raw=False), CHANNELS)
    with pytest.raises(DatasetError, match="not valid"):
        make_transform({"raw": True, "colour": 1}, CHANNELS)
