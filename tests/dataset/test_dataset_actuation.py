"""Actuation inputs (align.features.actuation): with the switch on, every
sample carries the latest motor state at or before it; samples without one
close enough are dropped and counted; a recording without motors is refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from contactguard.config import load_params
from contactguard.dataset.actuation import CABLE_INPUTS, bending_names, cable_residual_names
from contactguard.dataset.align import build_dataset
from contactguard.dataset.config import AlignConfig, FeatureSpec
from contactguard.errors import DatasetError
from support import vision as sy
from contactguard.vision.labels import label_frames

ROOT = Path(__file__).resolve().parents[2]
SCENE = sy.Scene(obstacles=(sy.Oval(228, 128, 22, 15, 30),))
MOTOR_PERIOD_NS = 7_000_000  # not the FBG's 10 ms, so the backward merge has to choose


@pytest.fixture(scope="module")
def params():  # type: ignore[no-untyped-def]
    return load_params(ROOT / "params.yaml")


@pytest.fixture(scope="module")
def data(params):  # type: ignore[no-untyped-def]
    s = sy.make_session("off0", SCENE, duration_s=8.0, seed=3)
    labels = label_frames(s.frames, params.vision, progress=False)
    t0 = int(s.fbg["t_ns"].min())
    t_motor = t0 - 2_000_000 + MOTOR_PERIOD_NS * np.arange(8.0e9 // MOTOR_PERIOD_NS + 2, dtype=np.int64)
    k = np.arange(t_motor.size, dtype=np.float64)
    # each state identifies itself: its index in the positions, a known law in the tensions
    motors = pd.DataFrame(
        {
            "session_id": "off0", "t_ns": t_motor,
            "position_left_m": 1e-3 * k, "position_right_m": -1e-3 * k,
            "tension_left_n": 5.0 + 0.01 * k, "tension_right_n": 5.0 - 0.002 * k,
        }
    )
    return s, labels, motors


def _cfg(params, **features):  # type: ignore[no-untyped-def]
    spec = {**params.align.features.model_dump(), "actuation": True, "actuation_for": "all", "actuation_signals": ["position", "tension"], **features}
    return AlignConfig.model_validate({**params.align.model_dump(), "features": spec})


def test_each_sample_gets_the_latest_motor_state_at_or_before_it(data, params) -> None:  # type: ignore[no-untyped-def]
    s, labels, motors = data
    cfg = _cfg(params, actuation_signals=["position", "tension", "bend", "tension_balance"], actuation_tolerance_s=0.005)
    offline, _, meta, report = build_dataset(s.sessions, s.fbg, labels, s.ground_truth, cfg, motors=motors, progress=False)
    actuation = ["position_left_m", "position_right_m", "tension_left_n", "tension_right_n", "bend_cmd_rad", "tension_diff_n", "tension_sum_n"]
    assert meta["feature_columns"][-7:] == actuation and meta["features"]["actuation"] is True
    assert list(offline.columns[-12:]) == [*actuation, "label", "gt_contact", "label_s_mm", "gt_s_mm", "gt_force_n"]
    t = offline["t_ns"].to_numpy()
    t_motor = motors["t_ns"].to_numpy()
    latest = np.searchsorted(t_motor, t, side="right") - 1
    assert (t - t_motor[latest] <= 5_000_000).all()
    np.testing.assert_allclose(offline["position_left_m"], 1e-3 * latest)
    np.testing.assert_allclose(offline["tension_right_n"], 5.0 - 0.002 * latest)
    # (u_l - u_r) / (2 r), r = 2.5 mm
    np.testing.assert_allclose(offline["bend_cmd_rad"], 2e-3 * latest / 5e-3)
    np.testing.assert_allclose(offline["tension_diff_n"], 0.012 * latest)
    np.testing.assert_allclose(offline["tension_sum_n"], 10.0 + 0.008 * latest)


def test_samples_without_a_motor_state_in_tolerance_are_dropped_and_counted(data, params) -> None:  # type: ignore[no-untyped-def]
    s, labels, motors = data
    fbg_only, *_, plain = build_dataset(s.sessions, s.fbg, labels, s.ground_truth, params.align, progress=False)
    cfg = _cfg(params, actuation_tolerance_s=0.004)
    offline, _, _, report = build_dataset(s.sessions, s.fbg, labels, s.ground_truth, cfg, motors=motors, progress=False)
    # a state every 7 ms, a sample every 10 ms: the last state is 0..6 ms back,
    # each lag in whole ms equally often, so 2 in 7 samples are more than 4 ms away
    t = fbg_only["t_ns"].to_numpy()
    t_motor = motors["t_ns"].to_numpy()
    expected = int(((t - t_motor[np.searchsorted(t_motor, t, side="right") - 1]) > 4_000_000).sum())
    assert 0.25 * len(t) < expected < 0.32 * len(t)
    r = report["per_session"]["off0"]
    assert r["actuation_dropped_samples"] == expected == report["actuation"]["dropped_samples"]
    assert len(offline) == len(fbg_only) - expected == r["labelled_samples"]
    assert r["dropped_samples"] == plain["per_session"]["off0"]["dropped_samples"] + expected


def test_a_recording_without_motors_is_refused_in_one_line_when_on(data, params) -> None:  # type: ignore[no-untyped-def]
    s, labels, motors = data
    for absent in (None, motors.iloc[0:0]):
        with pytest.raises(DatasetError) as err:
            build_dataset(s.sessions, s.fbg, labels, s.ground_truth, _cfg(params), motors=absent, progress=False)
        msg = str(err.value)
        assert "\n" not in msg and "session off0 has no motor state" in msg and "align.features.actuation=false" in msg


def test_by_default_the_detector_reads_fbg_only_and_the_regressors_the_cable_residuals(data, params) -> None:  # type: ignore[no-untyped-def]
    s, labels, motors = data
    assert FeatureSpec().actuation is False  # the spec's own default: the paper's, FBG only
    # the pipeline's default (conf/align): the detector FBG-only, the regressors also the cable residuals
    offline, _, meta, report = build_dataset(s.sessions.assign(placement_id="free0"), s.fbg, labels, s.ground_truth, params.align, motors=motors, progress=False)
    assert not {"position_left_m", "tension_left_n", *CABLE_INPUTS} & set(offline.columns)
    assert not set(meta["feature_columns"]) & set(cable_residual_names(meta["channel_names"]))
    assert meta["regressor_columns"] == cable_residual_names(meta["channel_names"]) and report["actuation"]["for"] == "regressors"


def test_a_cable_model_of_another_map_is_refused_in_one_line() -> None:
    with pytest.raises(ValueError, match="cable_model has 4 rows but cable_map 'tension_cubic' has 5 terms; refit it"):
        FeatureSpec(actuation=True, actuation_signals=("cable_residual",), cable_map="tension_cubic", cable_model=((0.0,) * 6,) * 4)


def test_an_empty_signal_list_is_refused_when_on() -> None:
    with pytest.raises(ValueError, match="actuation_signals is empty"):
        FeatureSpec(actuation=True, actuation_signals=())


@pytest.mark.parametrize("cable_map", ["linear", "tension_cubic"])
def test_cable_residuals_are_the_bending_the_free_sweeps_map_does_not_explain(data, params, cable_map) -> None:  # type: ignore[no-untyped-def]
    """Align's residuals are the bending less the least-squares map of the
    free sweeps from [1, T_1 - T_2, T_1 + T_2, u_1 - u_2] (and (T_1 - T_2)^3
    with tension_cubic), computed here by hand from the same rows."""
    s, labels, motors = data
    sessions = s.sessions.assign(placement_id="free0")  # the calibration's free sweeps
    cfg = _cfg(params, actuation_signals=["cable_residual"], cable_map=cable_map)
    offline, _, meta, report = build_dataset(sessions, s.fbg, labels, s.ground_truth, cfg, motors=motors, progress=False)
    channels = meta["channel_names"]
    names = cable_residual_names(channels)
    assert len(names) == 13 and meta["feature_columns"][-13:] == names
    assert not set(CABLE_INPUTS) & set(offline.columns)
    spec = FeatureSpec.model_validate(meta["features"])  # the fitted map travels with the spec
    coef = np.asarray(spec.cable_model)
    terms = 4 if cable_map == "linear" else 5
    assert coef.shape == (terms, 6) and report["actuation"]["cable_model"]["sessions"] == ["off0"]
    assert report["actuation"]["cable_model"]["map"] == cable_map and len(report["actuation"]["cable_model"]["inputs"]) == terms
    assert ("cable_map" in meta["features"]) == (cable_map != "linear")  # a linear spec reads as before
    # the same rows' bending vectors, computed on their own, and their latest motor state
    bend_cfg = _cfg(params, actuation=False, shape=False, bending=True, temporal={"lags_ms": []}, reference_wavelength_nm=spec.reference_wavelength_nm)
    plain, *_ = build_dataset(sessions, s.fbg, labels, s.ground_truth, bend_cfg, progress=False)
    rows = offline[["t_ns"]].merge(plain, on="t_ns", how="left", validate="one_to_one")
    bend = rows[bending_names(channels)].to_numpy()
    m = motors.iloc[np.searchsorted(motors["t_ns"].to_numpy(), offline["t_ns"].to_numpy(), side="right") - 1]
    tl, tr = m["tension_left_n"].to_numpy(), m["tension_right_n"].to_numpy()
    design = np.column_stack([np.ones(len(m)), tl - tr, tl + tr, m["position_left_m"].to_numpy() - m["position_right_m"].to_numpy()])
    if cable_map == "tension_cubic":
        design = np.column_stack([design, (tl - tr) ** 3])
    ok = np.isfinite(bend).all(axis=1)
    expected_coef, *_ = np.linalg.lstsq(design[ok], bend[ok], rcond=None)
    np.testing.assert_allclose(coef, expected_coef, rtol=1e-6, atol=1e-6 * np.abs(expected_coef).max())
    residual = bend - design @ coef
    np.testing.assert_allclose(offline[names[:6]].to_numpy()[ok], residual[ok], atol=1e-6)
    norm = np.sqrt((residual[ok] ** 2).sum(axis=1)) + 1.0
    np.testing.assert_allclose(offline["cable_res_norm_ppm"].to_numpy()[ok], norm, atol=1e-6)
    np.testing.assert_allclose(offline[names[6:12]].to_numpy()[ok], residual[ok] / norm[:, None], atol=1e-9)


def test_cable_residuals_without_a_free_sweep_session_are_refused_in_one_line(data, params) -> None:  # type: ignore[no-untyped-def]
    s, labels, motors = data
    with pytest.raises(DatasetError) as err:
        build_dataset(s.sessions, s.fbg, labels, s.ground_truth, _cfg(params, actuation_signals=["cable_residual"]), motors=motors, progress=False)
    msg = str(err.value)
    assert "\n" not in msg and "cable_residual" in msg and "free sweeps" in msg


def test_one_motor_message_maps_to_the_columns_align_merges_from_the_table() -> None:
    from contactguard.dataset.actuation import actuation_map, actuation_values, merged_names, state_columns

    names = ["left", "right", "roll"]
    rng = np.random.default_rng(3)
    table = pd.DataFrame({"t_ns": np.arange(50, dtype=np.int64)})
    for c in state_columns(names):
        table[c] = rng.normal(0.0, 1e-3, 50) if c.startswith("position") else rng.uniform(2.0, 20.0, 50)
    assert state_columns(names) == ["position_left_m", "position_right_m", "position_roll_m", "tension_left_n", "tension_right_n", "tension_roll_n"]
    spec = FeatureSpec(actuation=True, actuation_signals=("position", "tension", "bend", "tension_balance", "cable_residual"))
    expected = actuation_values(table, spec, names, "test")[merged_names(spec, names)].to_numpy()
    got = table[state_columns(names)].to_numpy() @ actuation_map(spec, names, "test").T
    assert got.shape == expected.shape == (50, 3 + 3 + 1 + 2 + 3)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-15)


def test_inputs_for_the_regressors_only_keep_every_sample_and_leave_the_detectors_columns_alone(data, params) -> None:  # type: ignore[no-untyped-def]
    s, labels, motors = data
    sessions = s.sessions.assign(placement_id="free0")
    both, _, both_meta, _ = build_dataset(sessions, s.fbg, labels, s.ground_truth, _cfg(params, actuation_signals=["cable_residual"]), motors=motors, progress=False)
    cfg = _cfg(params, actuation_signals=["cable_residual"], actuation_for="regressors")
    offline, _, meta, report = build_dataset(sessions, s.fbg, labels, s.ground_truth, cfg, motors=motors, progress=False)
    plain, _, plain_meta, _ = build_dataset(sessions, s.fbg, labels, s.ground_truth, _cfg(params, actuation=False), progress=False)
    # the detector's columns and rows are the FBG-only dataset's: no sample dropped for want of a motor state
    assert meta["feature_columns"] == plain_meta["feature_columns"]
    assert meta["regressor_columns"] == cable_residual_names(meta["channel_names"]) and "regressor_columns" not in plain_meta
    np.testing.assert_array_equal(offline["t_ns"].to_numpy(), plain["t_ns"].to_numpy())
    np.testing.assert_array_equal(offline[meta["feature_columns"]].to_numpy(), plain[plain_meta["feature_columns"]].to_numpy())
    # the samples with a motor state get the residuals the detector-and-regressor dataset gives them; the others NaN, counted
    res = meta["regressor_columns"]
    has = offline["t_ns"].isin(both["t_ns"]).to_numpy()
    assert 0 < (~has).sum() == report["actuation"]["missing_samples"] and report["actuation"]["dropped_samples"] == 0
    assert np.isnan(offline.loc[~has, res].to_numpy()).all()
    np.testing.assert_allclose(offline.loc[has, res].to_numpy(), both[res].to_numpy(), rtol=0, atol=1e-9)
    assert meta["features"]["actuation_for"] == "regressors" and "actuation_for" not in both_meta["features"]


def test_inputs_for_the_regressors_only_that_the_recordings_cannot_give_are_not_used_and_said_why(data, params) -> None:  # type: ignore[no-untyped-def]
    s, labels, motors = data
    cfg = _cfg(params, actuation_signals=["cable_residual"], actuation_for="regressors")
    plain, _, plain_meta, _ = build_dataset(s.sessions, s.fbg, labels, s.ground_truth, _cfg(params, actuation=False), progress=False)
    # no free-sweep session to fit the cable map on (s.sessions: placement off0), or no motor state at all
    for with_motors, why in ((motors, "no offline free-sweep"), (None, "no motor state")):
        offline, _, meta, report = build_dataset(s.sessions, s.fbg, labels, s.ground_truth, cfg, motors=with_motors, progress=False)
        # the FBG-only dataset, value for value (the spec says actuation off, with the signals configured)
        assert offline.equals(plain) and "regressor_columns" not in meta and meta["feature_columns"] == plain_meta["feature_columns"]
        assert meta["features"] == {**plain_meta["features"], "actuation_signals": ["cable_residual"]}
        assert why.replace("no offline free-sweep", "free-sweep sessions") in report["actuation"]["not_used"] or why in report["actuation"]["not_used"]
        assert report["actuation"]["signals"] == [] and "\n" not in report["actuation"]["not_used"]
    # asked for the detector too, the same recordings are refused, as before
    with pytest.raises(DatasetError, match="free-sweep"):
        build_dataset(s.sessions, s.fbg, labels, s.ground_truth, _cfg(params, actuation_signals=["cable_residual"]), motors=motors, progress=False)
