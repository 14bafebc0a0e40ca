"""A synthetic offline dataset with the columns of ``data/processed/offline.parquet``.

For tests and benchmarks when the simulator's dataset is not at hand (or is
too small to time the paper's grid). It mimics the structure that matters to
the learners, not the mechanics: per placement, a CM swept by a motor
command; contact when the command passes a placement-specific angle, which
bends the strain pattern along the three nodes; three fibres at 0/120/240°
read that strain as wavelength shifts (pm) with a common thermal drift, gain
mismatch and interrogator noise; the vision label lags the true contact by a
camera latency and flips now and then. So accuracy is high but below 100 %,
and leaving a placement out costs accuracy, as on the real rig.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

RATE_HZ = 100.0
PM_PER_MICROSTRAIN = 1.2
PM_PER_K = 10.0


def channel_names(n_fibres: int = 3, n_nodes: int = 3) -> list[str]:
    return [f"f{f}_n{n}" for f in range(n_fibres) for n in range(n_nodes)]


def make_offline(
    n_placements: int = 5,
    duration_s: float = 20.0,
    seed: int = 0,
    noise_pm: float = 2.0,
    label_flip: float = 0.005,
    latency_samples: int = 3,
) -> tuple[pd.DataFrame, dict[str, Any]]:
    """``(offline table, dataset.json dict)``: ``n_placements`` sessions of
    ``duration_s`` seconds at 100 Hz, one per obstacle placement."""
    rng = np.random.default_rng(seed)
    names = channel_names()
    n = int(round(duration_s * RATE_HZ))
    t = np.arange(n) / RATE_HZ
    theta = np.deg2rad([0.0, 120.0, 240.0])
    node_gain = np.array([1.15, 1.0, 0.8])  # distal stiffening: less curvature distally
    kappa_max = 40.0  # 1/m, about 80 degrees over 35 mm
    d_m = 0.2e-3  # fibre offset from the neutral axis
    # one sensor for every session: its bending plane is slightly off the
    # fibre frame and its gratings' gains differ by a few per cent
    phi = rng.normal(0.0, np.deg2rad(3.0))
    gains = rng.normal(1.0, 0.02, size=(3, 3))
    frames = []
    for p in range(n_placements):
        # the motor command: two slow sweeps, each session its own
        f1, f2 = rng.uniform(0.08, 0.2), rng.uniform(0.3, 0.6)
        u = 0.75 * np.sin(2 * np.pi * f1 * t + rng.uniform(0, 2 * np.pi)) + 0.25 * np.sin(
            2 * np.pi * f2 * t + rng.uniform(0, 2 * np.pi)
        )
        # placements alternate sides and move along the body, so every side
        # and most contact nodes are seen by the others
        side = 1.0 if p % 2 == 0 else -1.0
        onset = rng.uniform(0.3, 0.55)
        contact_node = (p // 2) % 3
        penetration = np.clip(side * u - onset, 0.0, None)
        # the obstacle holds the distal part back and loads the proximal part
        pattern = np.where(np.arange(3) >= contact_node, -0.9, 0.35) * rng.uniform(0.85, 1.15, size=3)
        kappa = kappa_max * (u[:, None] * node_gain[None, :] + side * penetration[:, None] * pattern[None, :])
        axial_ue = 80.0 * penetration  # contact force compresses the tube a little
        drift_k = np.cumsum(rng.normal(0.0, 0.002, size=n)) + rng.uniform(-0.2, 0.2)
        cols = {}
        for fi in range(3):
            for ni in range(3):
                strain_ue = -kappa[:, ni] * d_m * np.cos(theta[fi] - phi) * 1e6 - axial_ue
                shift_pm = gains[fi, ni] * PM_PER_MICROSTRAIN * strain_ue + PM_PER_K * drift_k
                cols[f"f{fi}_n{ni}"] = shift_pm + rng.normal(0.0, noise_pm, size=n)
        # the 3-fibre mean at a node cancels bending: axial load plus temperature
        for ni in range(3):
            cols[f"n{ni}_mean"] = (cols[f"f0_n{ni}"] + cols[f"f1_n{ni}"] + cols[f"f2_n{ni}"]) / 3.0
        gt = (penetration > 0).astype(np.int8)
        label = np.concatenate([np.zeros(latency_samples, dtype=np.int8), gt[: n - latency_samples]])
        flips = rng.random(n) < label_flip
        label = np.where(flips, 1 - label, label).astype(np.int8)
        frame = pd.DataFrame(
            {
                "session_id": f"offline-p{p}",
                "placement_id": p,
                "material": "abs",
                "role": "offline",
                "t_ns": (t * 1e9).astype(np.int64) + p * 10**12,
                **cols,
                "label": label,
                "gt_contact": gt,
                # where and how hard: the contact node's arc length (mm) as the camera
                # labels it, the true one, and a force that grows with the penetration
                "label_s_mm": np.where(label > 0, 12.0 + 10.0 * contact_node + np.random.default_rng(seed + 100 + p).normal(0.0, 0.3, size=n), np.nan),
                "gt_s_mm": np.where(gt > 0, 12.0 + 10.0 * contact_node, np.nan),
                "gt_force_n": 4.0 * penetration,
            }
        )
        frames.append(frame)
    df = pd.concat(frames, ignore_index=True)
    spec = {
        "feature_columns": names + [f"n{ni}_mean" for ni in range(3)],
        "channel_names": names,
        "features": {"kind": "wavelength_shift_pm+node_mean", "source": "tests/support/tuning.py"},
        "label": "label",
        "group": "placement_id",
        "location_label": "label_s_mm",
        "force_label": "gt_force_n",
        # as align writes it: here the shifts stand in for the raw wavelengths
        "wavelength_range_nm": {"min": df[names].min().tolist(), "max": df[names].max().tolist()},
    }
    return df, spec
