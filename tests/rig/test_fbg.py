"""The FBG model: sensitivities, temperature cancellation, channel layout, lost peaks."""

from __future__ import annotations

import numpy as np
import pytest

from contactguard.recordings.session import channel_name
from contactguard.rig.config import FbgConfig
from contactguard.rig.fbg import FbgSensor, build_sensor, interrogate, node_curvature, wavelengths_nm
from contactguard.rig.scenarios import Rig


def _sensor(rig: Rig, **changes: object) -> FbgSensor:
    cfg = FbgConfig.model_validate(FbgConfig().model_dump() | changes)
    return build_sensor(cfg, rig.rod, np.random.default_rng(5))


def _node_deviation(sensor: FbgSensor, wl: np.ndarray) -> np.ndarray:
    """Relative shift of each grating minus the mean over the fibres at its node, (T, F, Nn)."""
    rel = (wl / sensor.base_nm - 1.0).reshape(len(wl), sensor.n_fibres, sensor.n_nodes)
    return rel - rel.mean(axis=1, keepdims=True)


def test_three_fibre_mean_cancels_a_uniform_temperature_change(rig: Rig) -> None:
    # given a bent CM (different strain in every fibre) read by an ideal sensor
    sensor = _sensor(rig, gain_mismatch_min=0.0, gain_mismatch_max=0.0)
    kappa = np.array([[25.0, 15.0, 6.0]])
    axial = np.array([-3e-5])
    cold = wavelengths_nm(sensor, kappa, axial, np.zeros((1, 3)))
    warm = wavelengths_nm(sensor, kappa, axial, np.full((1, 3), 5.0))
    # when the whole sensor warms by 5 K every grating moves by 10-24 pm/K ...
    shift_pm_per_k = (warm - cold)[0] * 1e3 / 5.0
    assert ((shift_pm_per_k > 10) & (shift_pm_per_k < 25)).all()
    # ... but the deviations from the fibre mean at each node do not move
    dev_cold, dev_warm = _node_deviation(sensor, cold), _node_deviation(sensor, warm)
    assert np.abs(dev_cold).max() > 1e-3  # the bend is there
    assert np.abs(dev_warm - dev_cold).max() < 1e-12


def test_gain_mismatch_leaves_a_small_thermal_residue(rig: Rig) -> None:
    # with the rig's 1-3 % gain mismatch only the substrate-strain part leaks, a few percent of it
    sensor = _sensor(rig)
    kappa = np.zeros((1, 3))
    cold = wavelengths_nm(sensor, kappa, np.zeros(1), np.zeros((1, 3)))
    warm = wavelengths_nm(sensor, kappa, np.zeros(1), np.full((1, 3), 5.0))
    leak = np.abs(_node_deviation(sensor, warm) - _node_deviation(sensor, cold)).max()
    cfg = sensor.cfg
    substrate = (1 - cfg.photoelastic) * (cfg.substrate_cte_per_k - cfg.fibre_cte_per_k) * 5.0
    assert 0 < leak < 0.04 * substrate


def test_strain_sensitivity_is_about_1_2_pm_per_microstrain(rig: Rig) -> None:
    sensor = _sensor(rig, gain_mismatch_min=0.0, gain_mismatch_max=0.0)
    zero = wavelengths_nm(sensor, np.zeros((1, 3)), np.zeros(1), np.zeros((1, 3)))
    strained = wavelengths_nm(sensor, np.zeros((1, 3)), np.array([100e-6]), np.zeros((1, 3)))
    pm_per_ue = (strained - zero)[0] * 1e3 / 100.0
    assert np.allclose(pm_per_ue, 1.2, atol=0.05)


def test_bending_strains_the_fibres_by_their_angle(rig: Rig) -> None:
    sensor = _sensor(rig, twist_spread_deg=0.0, gain_mismatch_min=0.0, gain_mismatch_max=0.0)
    kappa = np.array([[20.0, 20.0, 20.0]])
    d = sensor.cfg.core_offset_mm * 1e-3
    wl = wavelengths_nm(sensor, kappa, np.zeros(1), np.zeros((1, 3)))
    eps = ((wl / sensor.base_nm - 1.0) / (1 - sensor.cfg.photoelastic)).reshape(3, 3)
    expected = -20.0 * d * np.cos(np.deg2rad([0.0, 120.0, 240.0]))
    assert np.allclose(eps, expected[:, None], rtol=1e-9)


def test_four_fibres_is_a_config_change(rig: Rig) -> None:
    sensor = _sensor(rig, fibre_angles_deg=[0.0, 90.0, 180.0, 270.0])
    assert len(sensor.channel_names) == 12
    assert sensor.channel_names[:4] == [channel_name(0, n) for n in range(3)] + [channel_name(1, 0)]
    wl = wavelengths_nm(sensor, np.ones((2, 3)), np.zeros(2), np.zeros((2, 3)))
    assert wl.shape == (2, 12)
    # distinct base wavelengths per grating, as on a real array
    assert len(np.unique(np.round(sensor.base_nm, 6))) == 12


def test_curvature_is_read_from_the_shape(rig: Rig) -> None:
    sensor = _sensor(rig)
    q = np.full((1, rig.rod.n_joints), 0.02)  # a uniform bend
    kappa = node_curvature(sensor, q)
    assert np.allclose(kappa, 0.02 / (rig.rod.length_m / rig.rod.n_joints))


def test_a_peak_that_leaves_its_window_is_lost(rig: Rig) -> None:
    sensor = _sensor(rig, random_loss_prob=0.0)
    kappa = np.array([[0.0, 0.0, 0.0], [200.0, 0.0, 0.0]])  # a kink at node 0
    clean = wavelengths_nm(sensor, kappa, np.zeros(2), np.zeros((2, 3)))
    read = interrogate(sensor, clean, np.random.default_rng(0))
    assert not np.isnan(read[0]).any()
    node0 = [f * 3 for f in range(3)]
    assert np.isnan(read[1, node0]).all() and not np.isnan(read[1, [1, 2, 4, 5, 7, 8]]).any()
    # and the noise is at the configured picometre level
    many = interrogate(sensor, np.repeat(clean[:1], 4000, axis=0), np.random.default_rng(1))
    assert np.nanstd(many - clean[0], axis=0).mean() * 1e3 == pytest.approx(sensor.cfg.noise_pm, rel=0.05)
