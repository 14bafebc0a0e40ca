"""Small synthetic sessions in the ingest tables' layout, drawn with OpenCV.

For tests and benchmarks that must run without the simulator: a constant-
curvature rod anchored at the bottom centre, oval obstacles, blur, noise and
uneven lighting, a camera with a known clock offset and drift, and FBG
wavelengths that follow the rod's curvature. The rod passes through obstacles
(there is no mechanics here); the ground-truth contact is geometric: the drawn rod
overlaps an obstacle (``signed_gap_px`` <= 0).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import cv2
import numpy as np
import pandas as pd

from contactguard.recordings.session import channel_name


@dataclass(frozen=True)
class Oval:
    cx_px: float
    cy_px: float
    ax_px: float  # semi-axes
    ay_px: float
    angle_deg: float = 0.0


@dataclass(frozen=True)
class Scene:
    # defaults: the simulator's camera (docs/rig.md): 3 px/mm, a 35 mm x 6 mm CM
    size: tuple[int, int] = (320, 240)  # width, height
    base_px: tuple[float, float] = (160.0, 210.0)
    length_px: float = 105.0
    width_px: int = 18
    mount_width_px: int = 48  # a dark block from the base to the bottom edge
    background: int = 205
    cm_grey: int = 55
    obstacle_grey: int = 70
    blur_sigma_px: float = 1.0
    noise_grey: float = 2.0
    vignette: float = 0.25  # relative darkening at the corners
    obstacles: tuple[Oval, ...] = field(default_factory=tuple)


def centreline(scene: Scene, bend_rad: float, n: int = 60) -> np.ndarray:
    """(n, 2) points of the rod bent to a constant curvature with tip angle ``bend_rad`` (0 = straight up)."""
    s = np.linspace(0.0, scene.length_px, n)
    theta = bend_rad * s / scene.length_px
    ds = np.diff(s, prepend=0.0)
    x = scene.base_px[0] + np.cumsum(np.sin(theta) * ds)
    y = scene.base_px[1] - np.cumsum(np.cos(theta) * ds)
    return np.stack([x, y], axis=1)


def obstacle_mask(scene: Scene) -> np.ndarray:
    w, h = scene.size
    mask = np.zeros((h, w), np.uint8)
    for o in scene.obstacles:
        cv2.ellipse(mask, (round(o.cx_px), round(o.cy_px)), (round(o.ax_px), round(o.ay_px)), o.angle_deg, 0, 360, 255, -1)
    return mask


def rod_mask(scene: Scene, bend_rad: float) -> np.ndarray:
    """The rod's pixels as drawn (before blur and noise), uint8 0/255."""
    w, h = scene.size
    mask = np.zeros((h, w), np.uint8)
    pts = np.round(centreline(scene, bend_rad) * 16).astype(np.int32)
    cv2.polylines(mask, [pts], False, 255, thickness=scene.width_px, lineType=cv2.LINE_8, shift=4)
    return mask


def obstacle_distances(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Distance (px) of every pixel to the nearest obstacle pixel, and into the obstacles."""
    obst = obstacle_mask(scene)
    return cv2.distanceTransform(255 - obst, cv2.DIST_L2, 5), cv2.distanceTransform(obst, cv2.DIST_L2, 5)


def signed_gap_px(scene: Scene, bend_rad: float, distances: tuple[np.ndarray, np.ndarray] | None = None) -> float:
    """Gap between the drawn rod and the nearest obstacle (px); minus the penetration when they overlap."""
    if not scene.obstacles:
        return float("inf")
    to_obst, into = distances if distances is not None else obstacle_distances(scene)
    rod = rod_mask(scene, bend_rad) > 0
    depth = float(into[rod].max())
    return -depth if depth > 0 else float(to_obst[rod].min())


def contact(scene: Scene, bend_rad: float, distances: tuple[np.ndarray, np.ndarray] | None = None) -> bool:
    """Ground truth: the drawn rod overlaps an obstacle."""
    return signed_gap_px(scene, bend_rad, distances) <= 0


def draw(scene: Scene, bend_rad: float, rng: np.random.Generator | None = None, obstacles: bool = True) -> np.ndarray:
    """The grey frame (uint8, HxW) of the rod at ``bend_rad`` among the scene's obstacles."""
    w, h = scene.size
    img = np.full((h, w), scene.background, np.float32)
    if obstacles:
        img[obstacle_mask(scene) > 0] = scene.obstacle_grey
    pts = np.round(centreline(scene, bend_rad) * 16).astype(np.int32)
    canvas = img.astype(np.uint8)
    if scene.mount_width_px:
        bx, by = scene.base_px
        half = scene.mount_width_px // 2
        cv2.rectangle(canvas, (round(bx) - half, round(by)), (round(bx) + half, h - 1), scene.cm_grey - 10, -1)
    cv2.polylines(canvas, [pts], False, scene.cm_grey, thickness=scene.width_px, lineType=cv2.LINE_8, shift=4)
    img = canvas.astype(np.float32)
    if scene.vignette:
        yy, xx = np.mgrid[0:h, 0:w]
        r2 = ((xx - w / 2) / (w / 2)) ** 2 + ((yy - h / 2) / (h / 2)) ** 2
        img *= 1.0 - scene.vignette * r2 / 2.0
    if scene.blur_sigma_px:
        img = cv2.GaussianBlur(img, (0, 0), scene.blur_sigma_px)
    if rng is not None and scene.noise_grey:
        img += rng.normal(0.0, scene.noise_grey, img.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8)


def encode(grey: np.ndarray, encoding: str = "png") -> bytes:
    ok, buf = cv2.imencode(".png" if encoding == "png" else ".jpg", grey)
    assert ok
    return buf.tobytes()


def bend_profile(t_s: np.ndarray, amplitude_rad: float = 1.6, seed: int = 0) -> np.ndarray:
    """A smooth, non-periodic sweep of the tip angle (sum of incommensurate sines)."""
    rng = np.random.default_rng(seed)
    f = np.array([0.13, 0.31, 0.07]) * (1 + 0.1 * rng.random(3))
    ph = rng.random(3) * 2 * np.pi
    a = np.array([0.6, 0.25, 0.15])
    return amplitude_rad * np.sum(a[:, None] * np.sin(2 * np.pi * f[:, None] * t_s[None, :] + ph[:, None]), axis=0)


@dataclass(frozen=True)
class SyntheticSession:
    """The ingest tables of one synthetic session (each with ``session_id`` first)."""

    sessions: pd.DataFrame
    fbg: pd.DataFrame
    frames: pd.DataFrame
    ground_truth: pd.DataFrame
    frame_contact: np.ndarray  # ground truth per frame (int8), for tests


def make_session(
    session_id: str,
    scene: Scene,
    *,
    role: str = "offline",
    material: str = "abs",
    placement_id: str | None = None,
    duration_s: float = 20.0,
    fbg_rate_hz: float = 100.0,
    camera_rate_hz: float = 30.0,
    offset_ns: int = 0,
    drift_ppm: float = 0.0,
    seed: int = 0,
    encoding: str = "png",
    fibres: int = 3,
    nodes: int = 3,
    t0_ns: int = 1_000_000_000,
) -> SyntheticSession:
    """A session: the rod sweeps (``bend_profile``), the camera stamps frames as
    ``stamp = scene + offset_ns + drift_ppm*1e-6*(scene - first_scene)``, as the
    simulator documents it, and the FBG reads the rod's curvature at each node."""
    rng = np.random.default_rng(seed)
    t_fbg_s = np.arange(0.0, duration_s, 1.0 / fbg_rate_hz)
    t_cam_s = np.arange(0.0, duration_s, 1.0 / camera_rate_hz)
    bend_fbg = bend_profile(t_fbg_s, seed=seed)
    bend_cam = bend_profile(t_cam_s, seed=seed)
    dist = obstacle_distances(scene) if scene.obstacles else None
    gt = np.array([contact(scene, b, dist) for b in bend_fbg], np.int8)
    frame_gt = np.array([contact(scene, b, dist) for b in bend_cam], np.int8)
    scene_ns = t0_ns + np.round(t_cam_s * 1e9).astype(np.int64)
    stamp_ns = scene_ns + offset_ns + np.round(drift_ppm * 1e-6 * (scene_ns - scene_ns[0])).astype(np.int64)
    frames = pd.DataFrame(
        {
            "session_id": session_id,
            "t_ns": stamp_ns,
            "frame_index": np.arange(len(t_cam_s), dtype=np.int64),
            "encoding": encoding,
            "data": [encode(draw(scene, b, rng), encoding) for b in bend_cam],
        }
    )
    # FBG: 35 mm rod, fibre 0.1 mm off axis, fibres at 0/120/240 deg, bending in the fibre-0 plane
    length_m, d_m = 0.035, 1e-4
    kappa = bend_fbg / length_m  # constant curvature, 1/m
    theta = np.deg2rad(np.arange(fibres) * 360.0 / fibres)
    temp_k = 0.5 * np.sin(2 * np.pi * t_fbg_s / 60.0)  # slow ambient drift
    names = [channel_name(f, n) for f in range(fibres) for n in range(nodes)]
    cols: dict[str, object] = {"session_id": session_id, "t_ns": t0_ns + np.round(t_fbg_s * 1e9).astype(np.int64)}
    for f in range(fibres):
        for n in range(nodes):
            lam_b = 1530.0 + 5.0 * (f * nodes + n)
            strain = -kappa * d_m * np.cos(theta[f])
            lam = lam_b * (1 + 0.78 * strain + 6.7e-6 * temp_k) * (1 + 0.01 * (f - 1))
            cols[channel_name(f, n)] = lam + rng.normal(0.0, 1e-3, lam.shape)
    fbg = pd.DataFrame(cols)
    ground_truth = pd.DataFrame(
        {
            "session_id": session_id,
            "t_ns": fbg["t_ns"].to_numpy(),
            "contact": gt,
            "contact_s_m": np.where(gt > 0, length_m, np.nan),
            "force_n": gt.astype(float),
            "penetration_m": np.zeros(len(gt)),
        }
    )
    meta = {
        "session_id": session_id,
        "role": role,
        "material": material,
        "placement_id": placement_id or session_id,
        "channel_names": names,
        "fbg_rate_hz": fbg_rate_hz,
        "camera_rate_hz": camera_rate_hz,
        "motor_names": ["left", "right"],
        "seed": seed,
        "extra": {"camera_clock": {"offset_ns": int(offset_ns), "drift_ppm": float(drift_ppm)}},
    }
    sessions = pd.DataFrame(
        [
            {
                "session_id": session_id,
                "role": role,
                "material": material,
                "placement_id": meta["placement_id"],
                "seed": seed,
                "source_format": "synthetic",
                "source_path": "",
                "n_fbg": len(fbg),
                "n_frames": len(frames),
                "has_camera": True,
                "channel_names": json.dumps(names),
                "meta_json": json.dumps(meta),
            }
        ]
    )
    return SyntheticSession(sessions, fbg, frames, ground_truth, frame_gt)


def concat(parts: list[SyntheticSession]) -> SyntheticSession:
    return SyntheticSession(
        *(pd.concat([getattr(p, k) for p in parts], ignore_index=True) for k in ("sessions", "fbg", "frames", "ground_truth")),
        frame_contact=np.concatenate([p.frame_contact for p in parts]),
    )
