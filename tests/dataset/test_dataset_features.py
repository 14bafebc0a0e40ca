"""Per-sample features: the paper's raw wavelengths by default; differential
strain that cancels temperature; the bending vector; the scale-free bending
profile (shape); a reference wavelength that removes the gratings' offsets,
fitted on offline sessions only; fast for one row."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

from contactguard.dataset.config import FeatureSpec
from contactguard.dataset.features import compute, feature_names, make_transform
from contactguard.errors import DatasetError

CHANNELS = [f"f{f}_n{n}" for f in range(3) for n in range(3)]
BASE = np.array([1535.0 + 4.0 * n + 0.1 * f for f in range(3) for n in range(3)])
ALL = FeatureSpec(raw=True, differential=True, bending=True)
REF = tuple(float(v) for v in BASE)  # the unstrained wavelengths
SHAPE = FeatureSpec(raw=False, shape=True, reference_wavelength_nm=REF)
EVERYTHING = FeatureSpec(raw=True, differential=True, bending=True, shape=True, reference_wavelength_nm=REF)
SHAPE_NAMES = ["n0_shape_x", "n0_shape_y", "n1_shape_x", "n1_shape_y", "n2_shape_x", "n2_shape_y", "bend_norm_ppm"]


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


def test_a_lost_peak_spoils_the_shape_of_every_node() -> None:
    # the shape features share one norm over all nodes
    w = _wavelengths(np.array([10.0, 5.0, 2.0]), 0.3)
    w[CHANNELS.index("f1_n2")] = np.nan
    names = feature_names(EVERYTHING, CHANNELS)
    bad = {n for n, v in zip(names, compute(w, EVERYTHING, CHANNELS)[0]) if np.isnan(v)}
    assert bad == {"f1_n2", "f0_n2_diff_ppm", "f1_n2_diff_ppm", "f2_n2_diff_ppm", "n2_bend_x_ppm", "n2_bend_y_ppm", *SHAPE_NAMES}


def test_shape_is_the_bending_profile_over_its_norm() -> None:
    assert feature_names(SHAPE, CHANNELS) == SHAPE_NAMES
    assert feature_names(EVERYTHING, CHANNELS)[-7:] == SHAPE_NAMES
    w = _wavelengths(np.array([20.0, 12.0, 4.0]), 0.7)
    bend = make_transform(FeatureSpec(raw=False, bending=True, reference_wavelength_nm=REF), CHANNELS)(w)[0]
    out = make_transform(SHAPE, CHANNELS)(w)[0]
    norm = np.sqrt(np.sum(bend**2) + 300.0**2)
    assert np.allclose(out[:6], bend / norm, rtol=1e-12) and np.isclose(out[6], norm, rtol=1e-12)


def test_shape_does_not_depend_on_the_cable_tension() -> None:
    # free bending: curvature ~ tension / EI(s); the profile's shape stays, its scale does not
    profile = np.array([20.0, 12.0, 4.0])  # ~ 1/EI at the nodes
    exact = make_transform(SHAPE.model_copy(update={"shape_eps_ppm": 1e-3}), CHANNELS)
    default = make_transform(SHAPE, CHANNELS)
    low, high = _wavelengths(profile, 0.7), _wavelengths(3.0 * profile, 0.7)
    assert np.abs(exact(high)[0, :6] - exact(low)[0, :6]).max() < 2e-3  # what is left: second order in the strain
    assert np.abs(default(high)[0, :6] - default(low)[0, :6]).max() < 0.02  # eps = 300 ppm vs norms of ~1.9k and ~5.6k ppm
    assert default(high)[0, 6] > 2.5 * default(low)[0, 6]  # the scale is in bend_norm_ppm
    # a contact changes the shape: the tip held back while the base bends on
    contact = default(_wavelengths(np.array([30.0, 14.0, 0.5]), 0.7))
    assert np.abs(contact[0, :6] - default(low)[0, :6]).max() > 0.1


def test_shape_ignores_a_uniform_temperature_change() -> None:
    t = make_transform(SHAPE, CHANNELS)
    kappa = np.array([20.0, 12.0, 4.0])
    cold, warm = t(_wavelengths(kappa, 0.4)), t(_wavelengths(kappa, 0.4, temp_k=20.0, axial=2e-4))
    assert np.abs(warm[0, :6] - cold[0, :6]).max() < 1e-3 and abs(warm[0, 6] - cold[0, 6]) < 1.0


def test_the_reference_removes_the_gratings_static_offsets() -> None:
    # the gratings of a node differ in base wavelength (0.1 nm per fibre here,
    # ~65 ppm): without a reference a straight CM shows a bend
    straight = _wavelengths(np.zeros(3), 0.0)
    no_ref = make_transform(FeatureSpec(raw=False, differential=True, bending=True, shape=True), CHANNELS)(straight)[0]
    ref = make_transform(EVERYTHING.model_copy(update={"raw": False}), CHANNELS)(straight)[0]
    assert np.abs(no_ref[9:15]).max() > 30.0
    assert np.abs(ref[:15]).max() < 1e-6  # differential and bending vanish
    assert np.abs(ref[15:21]).max() < 1e-8 and np.isclose(ref[21], 300.0)  # flat profile, the norm is eps
    # and with it a bend reads its own size, with nothing subtracted
    b = make_transform(FeatureSpec(raw=False, bending=True, reference_wavelength_nm=REF), CHANNELS)(_wavelengths(np.array([20.0, 10.0, 5.0]), 1.0))[0]
    assert np.allclose(np.hypot(b[0::2], b[1::2]), 0.78 * np.array([20.0, 10.0, 5.0]) * 1e2, rtol=0.02)
    # raw stays the raw wavelengths
    assert np.array_equal(make_transform(EVERYTHING, CHANNELS)(straight)[0, :9], straight)


def test_a_reference_of_the_wrong_length_or_sign_is_refused() -> None:
    with pytest.raises(DatasetError, match="8 values for 9 channels"):
        make_transform(FeatureSpec(shape=True, reference_wavelength_nm=REF[:8]), CHANNELS)
    with pytest.raises(DatasetError, match="not valid"):
        make_transform({"shape": True, "reference_wavelength_nm": [0.0] * 9}, CHANNELS)


@pytest.mark.parametrize("spec", [ALL, EVERYTHING, SHAPE], ids=["raw+differential+bending", "everything", "shape"])
def test_many_rows_equal_row_by_row_and_spec_round_trips_as_dict(spec: FeatureSpec) -> None:
    rng = np.random.default_rng(0)
    rows = np.stack([_wavelengths(rng.uniform(-30, 30, 3), rng.uniform(0, 6), temp_k=rng.uniform(-5, 5)) for _ in range(50)])
    rows[[3, 17], [1, 5]] = np.nan  # lost peaks
    batch = make_transform(spec, CHANNELS)(rows)
    from_dict = make_transform(json.loads(json.dumps(spec.model_dump(mode="json"))), CHANNELS)
    single = np.vstack([from_dict(r) for r in rows])
    assert batch.shape == (50, len(feature_names(spec, CHANNELS)))
    assert np.array_equal(np.isnan(batch), np.isnan(single)) and np.isnan(batch[3]).any()
    assert np.allclose(batch, single, rtol=1e-12, atol=1e-9, equal_nan=True)


@pytest.mark.parametrize("spec", [ALL, EVERYTHING], ids=["raw+differential+bending", "everything"])
def test_one_row_is_fast_enough_for_a_1khz_runner(spec: FeatureSpec) -> None:
    t = make_transform(spec, CHANNELS)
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


@pytest.fixture(scope="module")
def free_sessions():  # type: ignore[no-untyped-def]
    """Two short synthetic sessions with nothing to hit, and their labels."""
    from contactguard.config import load_params
    from support import vision as sy
    from contactguard.vision.labels import label_frames

    params = load_params(Path(__file__).resolve().parents[2] / "params.yaml")
    s = sy.concat(
        [
            sy.make_session("off0", sy.Scene(), duration_s=6.0, offset_ns=30_000_000, seed=1),
            sy.make_session("uns0", sy.Scene(), role="unseen", material="gelatin", duration_s=6.0, seed=2),
        ]
    )
    return params, s, label_frames(s.frames, params.vision, progress=False)


def test_the_reference_is_fitted_on_offline_sessions_only(free_sessions) -> None:  # type: ignore[no-untyped-def]
    from contactguard.dataset.align import build_dataset

    params, s, labels = free_sessions
    cfg = params.align.model_copy(update={"features": SHAPE.model_copy(update={"reference_wavelength_nm": None}), "reference_window_s": 0.5})
    off, uns, meta, report = build_dataset(s.sessions, s.fbg, labels, None, cfg, progress=False)
    ref = np.asarray(meta["features"]["reference_wavelength_nm"])
    fbg = s.fbg[s.fbg["session_id"] == "off0"]
    start = fbg[fbg["t_ns"] < fbg["t_ns"].min() + 5e8][CHANNELS].median().to_numpy()
    assert np.allclose(ref, start, rtol=0, atol=1e-9)
    assert list(report["reference_wavelength"]["sessions"]) == ["off0"]
    # the stored spec reproduces the stored columns (what train and the runner use)
    again = make_transform(meta["features"], CHANNELS)(fbg.set_index("t_ns").loc[off["t_ns"], CHANNELS].to_numpy())
    assert np.allclose(again, off[meta["feature_columns"]].to_numpy(), rtol=1e-12, atol=1e-12)
    # moving the unseen session changes nothing offline
    shifted = s.fbg.copy()
    shifted.loc[shifted["session_id"] == "uns0", CHANNELS] += 0.5
    off2, _, meta2, _ = build_dataset(s.sessions, shifted, labels, None, cfg, progress=False)
    assert meta2["features"] == meta["features"]
    assert np.array_equal(off2[meta["feature_columns"]].to_numpy(), off[meta["feature_columns"]].to_numpy())
    # a given reference is used as it is
    given = cfg.model_copy(update={"features": SHAPE})
    _, _, meta3, report3 = build_dataset(s.sessions, s.fbg, labels, None, given, progress=False)
    assert meta3["features"]["reference_wavelength_nm"] == list(REF) and report3["reference_wavelength"]["source"] == "config"


def test_a_collision_in_the_reference_window_is_refused_naming_the_session(free_sessions) -> None:  # type: ignore[no-untyped-def]
    from contactguard.dataset.align import build_dataset

    params, s, labels = free_sessions
    cfg = params.align.model_copy(update={"features": SHAPE.model_copy(update={"reference_wavelength_nm": None}), "reference_window_s": 0.5})
    hit = labels.copy()
    first = hit[hit["session_id"] == "off0"]["t_ns"].min()
    hit.loc[(hit["session_id"] == "off0") & (hit["t_ns"] < first + 3e8), "collision"] = 1
    with pytest.raises(DatasetError, match="session off0: the camera sees a collision"):
        build_dataset(s.sessions, s.fbg, hit, None, cfg, progress=False)
    # frames missing at the start: refused as well
    late = labels[~((labels["session_id"] == "off0") & (labels["t_ns"] < first + 1e9))]
    with pytest.raises(DatasetError, match="session off0: only 0 of its 50 FBG samples"):
        build_dataset(s.sessions, s.fbg, late, None, cfg, progress=False)
    # the unseen session's start is never looked at
    uns_hit = labels.copy()
    u0 = uns_hit[uns_hit["session_id"] == "uns0"]["t_ns"].min()
    uns_hit.loc[(uns_hit["session_id"] == "uns0") & (uns_hit["t_ns"] < u0 + 3e8), "collision"] = 1
    build_dataset(s.sessions, s.fbg, uns_hit, None, cfg, progress=False)


@pytest.mark.parametrize("spec", [FeatureSpec(), ALL, EVERYTHING, SHAPE], ids=["raw", "raw+differential+bending", "everything", "shape"])
def test_the_runners_row_transform_equals_the_batch_transform(spec: FeatureSpec) -> None:
    from contactguard.dataset.features import make_row_transform

    rng = np.random.default_rng(1)
    rows = np.stack([_wavelengths(rng.uniform(-30, 30, 3), rng.uniform(0, 6), temp_k=rng.uniform(-5, 5)) for _ in range(50)])
    rows[[3, 17], [1, 5]] = np.nan  # lost peaks take the general path
    batch = make_transform(spec, CHANNELS)(rows)
    out = np.zeros(batch.shape[1])
    row = make_row_transform(spec, CHANNELS, out)
    single = []
    for r in rows:
        row(r)
        single.append(out.copy())
    assert np.array_equal(np.isnan(batch), np.isnan(single))
    assert np.allclose(batch, single, rtol=1e-13, atol=1e-10, equal_nan=True)
