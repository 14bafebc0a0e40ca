"""The FBG sensor: strain of each grating from the solved shape, wavelength
shifts, and the interrogator's noise and lost peaks.

Strain of fibre ``i`` at node ``n`` (fibre core at distance ``d`` from the
sensor's neutral axis, at angle ``theta_i`` in its cross-section)::

    eps = -kappa(s_n) d cos(theta_i - phi_n) + eps_axial + (a_sub - a_f) dT

``kappa(s_n)`` is the curvature averaged over the grating's length, ``phi_n``
the bending plane in the sensor's frame at that node (with the rig's small
twist), ``eps_axial`` the compression of the tube by the two cables and the
last term the expansion of the NiTi substrate the fibre is bonded to. The
grating reads::

    dlambda / lambda_B = (1 - p_e) g eps + (a_f + xi) dT

with ``g`` the grating's strain-transfer gain (1-3 % off one). Temperature is
the same for every fibre at one node, so the fibre mean at a node carries it
and the deviations from that mean do not (up to ``g``'s mismatch on the
substrate term).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contactguard.recordings.session import channel_name
from contactguard.rig.config import FbgConfig
from contactguard.rig.mechanics import Rod


@dataclass(frozen=True)
class FbgSensor:
    """One rig's sensor. Channels are fibre-major: channel ``f * n_nodes + n``."""

    channel_names: list[str]
    fibre_angle_rad: np.ndarray  # (F,)
    node_s_m: np.ndarray  # (Nn,)
    bend_plane_rad: np.ndarray  # (Nn,) phi_n, with the rig's twist
    base_nm: np.ndarray  # (C,) actual Bragg wavelength at the reference temperature
    window_centre_nm: np.ndarray  # (C,) centre of the interrogator's window
    gain: np.ndarray  # (C,)
    curvature_weights: np.ndarray  # (Nn, N): kappa at nodes (1/m) = weights @ q (rad)
    cfg: FbgConfig

    @property
    def n_fibres(self) -> int:
        return len(self.fibre_angle_rad)

    @property
    def n_nodes(self) -> int:
        return len(self.node_s_m)


def build_sensor(cfg: FbgConfig, rod: Rod, rng: np.random.Generator) -> FbgSensor:
    """The rig's sensor from config; ``rng`` draws the per-grating constants (fixed per rig)."""
    n_f, n_n = len(cfg.fibre_angles_deg), len(cfg.node_positions_mm)
    node_s = np.asarray(cfg.node_positions_mm) * 1e-3
    half = cfg.grating_length_mm * 0.5e-3
    if np.any(node_s - half < 0) or np.any(node_s + half > rod.length_m):
        raise ValueError(
            f"sim.fbg.node_positions_mm {cfg.node_positions_mm}: every grating must lie on the "
            f"{rod.length_m * 1e3:g} mm rod; move the nodes or shorten sim.fbg.grating_length_mm"
        )
    # kappa(s) interpolates the joint curvatures q_j / h linearly; a grating reads its mean.
    joint_s = rod.joint_s_m
    h = float(rod.piece_length_m[1])
    samples = np.linspace(-half, half, 25)
    eye = np.eye(rod.n_joints)
    weights = np.zeros((n_n, rod.n_joints))
    for n, s in enumerate(node_s):
        hats = np.stack([np.interp(s + samples, joint_s, eye[j]) for j in range(rod.n_joints)], axis=1)
        weights[n] = hats.mean(axis=0) / h
    twist = np.deg2rad(cfg.twist_spread_deg) * rng.standard_normal(n_n)
    centre = np.tile(cfg.base_wavelength_nm + cfg.grating_spacing_nm * np.arange(n_n), n_f)
    base = centre + cfg.base_spread_nm * rng.standard_normal(n_f * n_n)
    sign = rng.choice([-1.0, 1.0], size=n_f * n_n)
    gain = 1.0 + sign * rng.uniform(cfg.gain_mismatch_min, cfg.gain_mismatch_max, size=n_f * n_n)
    return FbgSensor(
        channel_names=[channel_name(f, n) for f in range(n_f) for n in range(n_n)],
        fibre_angle_rad=np.deg2rad(np.asarray(cfg.fibre_angles_deg)),
        node_s_m=node_s,
        bend_plane_rad=np.deg2rad(cfg.bend_plane_deg) + twist,
        base_nm=base,
        window_centre_nm=centre,
        gain=gain,
        curvature_weights=weights,
        cfg=cfg,
    )


def node_curvature(sensor: FbgSensor, q: np.ndarray) -> np.ndarray:
    """Curvature (1/m) averaged over each grating, (T, Nn), of shapes ``q`` (T, N) rad."""
    return q @ sensor.curvature_weights.T


def wavelengths_nm(
    sensor: FbgSensor,
    curvature_per_m: np.ndarray,
    axial_strain: np.ndarray,
    temperature_k: np.ndarray,
) -> np.ndarray:
    """Noise-free peak wavelengths (nm), (T, C).

    ``curvature_per_m`` (T, Nn) at the nodes, ``axial_strain`` (T,) of the
    tube (negative in compression), ``temperature_k`` (T, Nn) above the
    reference temperature at which the gratings read ``base_nm``.
    """
    cfg = sensor.cfg
    d = cfg.core_offset_mm * 1e-3
    # (Nn, F): cos(theta_i - phi_n), laid out fibre-major as the channels are
    cos = np.cos(sensor.fibre_angle_rad[None, :] - sensor.bend_plane_rad[:, None])
    bend = -(curvature_per_m[:, None, :] * d) * cos.T[None, :, :]  # (T, F, Nn)
    substrate = (cfg.substrate_cte_per_k - cfg.fibre_cte_per_k) * temperature_k  # (T, Nn)
    eps = bend + axial_strain[:, None, None] + substrate[:, None, :]
    t = sensor.n_fibres * sensor.n_nodes
    eps = eps.reshape(len(curvature_per_m), t)
    temp = np.tile(temperature_k, (1, sensor.n_fibres))
    rel = (1.0 - cfg.photoelastic) * sensor.gain * eps + (cfg.fibre_cte_per_k + cfg.thermo_optic_per_k) * temp
    return sensor.base_nm * (1.0 + rel)


def interrogate(sensor: FbgSensor, clean_nm: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """What the interrogator reports for ``clean_nm`` (T, C): Gaussian noise,
    NaN for a peak outside its window, and rare random losses."""
    cfg = sensor.cfg
    out = clean_nm + cfg.noise_pm * 1e-3 * rng.standard_normal(clean_nm.shape)
    lost = np.abs(out - sensor.window_centre_nm) > cfg.window_half_width_nm
    lost |= rng.random(clean_nm.shape) < cfg.random_loss_prob
    out[lost] = np.nan
    return out


def ambient_temperature_k(n: int, rate_hz: float, cfg: FbgConfig, rng: np.random.Generator) -> np.ndarray:
    """Ambient temperature above the reference (K), (n,) samples: a session
    offset, a linear drift of U(min, max) K/min with a random sign, and a
    slow Ornstein-Uhlenbeck wobble (30 s)."""
    t = np.arange(n) / rate_hz
    rate = rng.choice([-1.0, 1.0]) * rng.uniform(cfg.drift_k_per_min_min, cfg.drift_k_per_min_max) / 60.0
    offset = cfg.ambient_offset_k * rng.standard_normal()
    tau = 30.0
    a = np.exp(-1.0 / (rate_hz * tau))
    kicks = cfg.drift_wobble_k * np.sqrt(1 - a * a) * rng.standard_normal(n)
    wobble = np.empty(n)
    x = cfg.drift_wobble_k * rng.standard_normal()
    for i in range(n):  # a first-order recursion; n is a few thousand
        x = a * x + kicks[i]
        wobble[i] = x
    return offset + rate * t + wobble


def hand_warming_k(
    contact: np.ndarray, contact_s_m: np.ndarray, node_s_m: np.ndarray, rate_hz: float, cfg: FbgConfig
) -> np.ndarray:
    """Warming (K) of each node by a touching hand, (T, Nn): a first-order rise
    toward ``hand_warming_k`` while touching (``contact`` (T,) bool), decay
    after, centred where the hand last touched (``contact_s_m`` (T,))."""
    n = len(contact)
    up = 1.0 - np.exp(-1.0 / (rate_hz * cfg.warm_time_s))
    down = 1.0 - np.exp(-1.0 / (rate_hz * cfg.cool_time_s))
    level = np.empty(n)
    where = np.empty(n)
    x, s = 0.0, float(node_s_m.mean())
    for i in range(n):
        if contact[i]:
            x += (cfg.hand_warming_k - x) * up
            s = float(contact_s_m[i])
        else:
            x -= x * down
        level[i], where[i] = x, s
    width = cfg.warm_width_mm * 1e-3
    return level[:, None] * np.exp(-0.5 * ((node_s_m[None, :] - where[:, None]) / width) ** 2)
