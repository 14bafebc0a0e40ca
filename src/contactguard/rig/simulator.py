"""Simulate sessions: solve the CM's equilibrium at every FBG sample and
every camera exposure, then read the sensors and render the frames.

``simulate_session`` turns one :class:`~contactguard.rig.scenarios.SessionPlan`
into a :class:`~contactguard.recordings.session.Session`; ``generate`` writes
the whole dataset (MCAP or CSV) with worker processes over sessions.
"""

from __future__ import annotations

import logging
import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from contactguard.recordings.session import Session, SessionMeta
from contactguard.rig.camera import Camera
from contactguard.rig.config import SimConfig
from contactguard.rig.fbg import ambient_temperature_k, hand_warming_k, interrogate, node_curvature, wavelengths_nm
from contactguard.rig.kernel import ABSENT, shape_from_row, shape_row, solve_sequence
from contactguard.rig.mechanics import contact_scale
from contactguard.rig.scenarios import Rig, SessionPlan, build_rig, command_profile, finger_at, plan_sessions

# progress of a long run, one line each (the contactguard command shows INFO)
log = logging.getLogger("contactguard.rig")

MOTOR_NAMES = ["left", "right"]
# Device clock of the first session: 2024-05-29T16:26:40Z; each session an hour later.
_EPOCH_NS = 1_717_000_000 * 10**9
_SESSION_GAP_NS = 3600 * 10**9


@dataclass
class SessionStats:
    """What one simulated session holds and what it cost."""

    session_id: str
    role: str
    material: str
    placement_id: str
    n_fbg: int
    n_frames: int
    contact_fraction: float
    lost_peak_fraction: float
    max_penetration_m: float
    max_force_n: float
    solves: int
    newton_iterations: int
    solve_s: float
    render_s: float
    bytes: int = 0

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def session_streams(seed: int) -> dict[str, np.random.Generator]:
    """The independent random streams of one session (clock, fbg, temperature, camera, motors)."""
    names = ("clock", "fbg", "temperature", "camera", "motors")
    return {n: np.random.default_rng(s) for n, s in zip(names, np.random.SeedSequence(seed).spawn(len(names)))}


def camera_clock(cfg: SimConfig, rng: np.random.Generator) -> dict[str, Any]:
    """The camera's clock against the interrogator: ``{"offset_ns", "drift_ppm"}``
    (docs/architecture.md: stamp = scene + offset + drift * 1e-6 * (scene - first scene))."""
    c = cfg.camera
    offset_ms = c.latency_ms + c.latency_spread_ms * rng.standard_normal()
    drift = float(rng.choice([-1.0, 1.0])) * abs(c.drift_ppm + c.drift_spread_ppm * rng.standard_normal())
    return {"offset_ns": int(round(offset_ms * 1e6)), "drift_ppm": float(drift)}


def contact_rows(plan: SessionPlan, times_s: np.ndarray) -> np.ndarray:
    """The kernel's obstacle rows (T, 1, 8) of ``plan`` at ``times_s``: the
    static obstacle, or the hand's finger where it touches (absent elsewhere)."""
    rows = np.empty((len(times_s), 1, 8))
    if plan.obstacle is not None:
        rows[:] = shape_row(plan.obstacle)
        return rows
    rows[:] = shape_row(None)
    starts = np.array([t.t_start_s for t in plan.touches])
    if not len(starts):
        return rows
    which = np.searchsorted(starts, times_s, side="right") - 1
    for i, t in enumerate(times_s):
        if which[i] >= 0:
            finger = finger_at(plan.touches[which[i]], float(t))
            if finger is not None:
                rows[i, 0] = shape_row(finger)
    return rows


@dataclass
class Solved:
    """Equilibria at a plan's times (in the order of the times given)."""

    q: np.ndarray  # (T, N) rad
    points_m: np.ndarray  # (T, N+1, 2) joints then tip
    tension_n: np.ndarray  # (T, 2) left, right
    penetration_m: np.ndarray  # (T,) deepest indentation into any obstacle
    force_n: np.ndarray  # (T,) total contact force
    contact_s_m: np.ndarray  # (T,) arc length of the strongest contact, NaN without
    shapes: np.ndarray  # (T, M, 8) kernel obstacle rows
    iterations: np.ndarray  # (T,) Newton iterations


def solve_plan(plan: SessionPlan, cfg: SimConfig, rig: Rig, times_s: np.ndarray) -> Solved:
    """The CM's equilibrium at every time of ``times_s`` (s, any order; solved
    in time order, each frame warm-started from the one before)."""
    rod = rig.rod
    order = np.argsort(times_s, kind="stable")
    sorted_times = times_s[order]
    u_left, u_right = rod.strokes_m(command_profile(plan.strokes, sorted_times))
    material = cfg.materials[plan.material]
    shapes = contact_rows(plan, sorted_times)
    k_scale = contact_scale(rod)
    kpen = np.tile(
        [material.stiffness_n_per_m * k_scale, material.viscous_stiffness_n_per_m * k_scale], (shapes.shape[1], 1)
    )
    relax = np.full(shapes.shape[1], 1.0 / material.relax_time_s)
    q_s, pts_s, ten_s, pen_s, force_s, s_s, it_s = solve_sequence(
        rod.stiffness_n_m_per_rad, rod.rest_angle_rad, rod.piece_length_m, rod.base_angle_rad, rod.radius_m,
        rod.lever_arm_m, rod.cable_stiffness_n_per_m, rod.max_tension_n, rod.capstan_mu,
        cfg.solver.tol_rad, cfg.solver.max_iter, sorted_times,
        np.stack([u_left, u_right], axis=1), shapes, kpen, relax, np.zeros(rod.n_joints),
    )
    inv = np.empty_like(order)
    inv[order] = np.arange(len(order))
    force_all = force_s[inv]
    strongest = np.argmax(force_all, axis=1)
    return Solved(
        q=q_s[inv],
        points_m=pts_s[inv],
        tension_n=ten_s[inv],
        penetration_m=pen_s[inv].max(axis=1),
        force_n=force_all.sum(axis=1),
        contact_s_m=s_s[inv][np.arange(len(inv)), strongest],
        shapes=shapes[inv],
        iterations=it_s[inv],
    )


def sample_times(plan: SessionPlan, cfg: SimConfig, camera_rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The session's FBG sample times and camera exposure times (s from its
    start); the camera's phase is the first draw from ``camera_rng``."""
    fbg_rate, cam_rate = cfg.fbg.rate_hz, cfg.camera.rate_hz
    n_fbg = int(round(plan.duration_s * fbg_rate))
    t_fbg = np.arange(n_fbg) * (int(round(1e9 / fbg_rate)) * 1e-9)
    phase = camera_rng.uniform(0.0, 1.0 / cam_rate)
    n_cam = int(np.floor((plan.duration_s - phase) * cam_rate))
    return t_fbg, phase + np.arange(n_cam) / cam_rate


def simulate_session(plan: SessionPlan, cfg: SimConfig, rig: Rig, ordinal: int = 0) -> tuple[Session, SessionStats]:
    """One session of ``plan`` on ``rig``; ``ordinal`` places it on the device clock."""
    rng = session_streams(plan.seed)
    rod, sensor = rig.rod, rig.sensor
    fbg_rate = cfg.fbg.rate_hz
    fbg_period_ns = int(round(1e9 / fbg_rate))
    t_fbg, t_cam = sample_times(plan, cfg, rng["camera"])
    n_fbg = len(t_fbg)

    times = np.concatenate([t_fbg, t_cam])
    u_left, u_right = rod.strokes_m(command_profile(plan.strokes, times))

    t0 = time.process_time()
    solved = solve_plan(plan, cfg, rig, times)
    solve_s = time.process_time() - t0
    q_all, pts_all, tension = solved.q, solved.points_m, solved.tension_n
    pen, force, s_contact = solved.penetration_m, solved.force_n, solved.contact_s_m
    material = cfg.materials[plan.material]

    f_idx = np.arange(n_fbg)
    contact = pen[f_idx] > 0
    t0_ns = _EPOCH_NS + ordinal * _SESSION_GAP_NS
    t_ns = t0_ns + f_idx.astype(np.int64) * fbg_period_ns

    temperature = ambient_temperature_k(n_fbg, fbg_rate, cfg.fbg, rng["temperature"])[:, None]
    temperature = np.repeat(temperature, sensor.n_nodes, axis=1)
    if material.warms:
        temperature = temperature + hand_warming_k(contact, s_contact[f_idx], sensor.node_s_m, fbg_rate, cfg.fbg)
    axial = -(tension[f_idx].sum(axis=1)) / cfg.fbg.axial_stiffness_n
    clean = wavelengths_nm(sensor, node_curvature(sensor, q_all[f_idx]), axial, temperature)
    measured = interrogate(sensor, clean, rng["fbg"])
    fbg = pd.DataFrame(measured, columns=sensor.channel_names)
    fbg.insert(0, "t_ns", t_ns)

    tension_read = tension[f_idx] + cfg.cables.tension_noise_n * rng["motors"].standard_normal((n_fbg, 2))
    motors = pd.DataFrame(
        {
            "t_ns": t_ns,
            "position_left_m": u_left[f_idx],
            "position_right_m": u_right[f_idx],
            "tension_left_n": tension_read[:, 0],
            "tension_right_n": tension_read[:, 1],
        }
    )
    ground_truth = pd.DataFrame(
        {
            "t_ns": t_ns,
            "contact": contact.astype(np.int8),
            "contact_s_m": np.where(contact, s_contact[f_idx], np.nan),
            "force_n": force[f_idx],
            "penetration_m": pen[f_idx],
        }
    )

    clock = camera_clock(cfg, rng["clock"])
    t1 = time.process_time()
    frames = _render(plan, cfg, rig, rng["camera"], pts_all, solved.shapes, n_fbg, t_cam, t0_ns, clock)
    render_s = time.process_time() - t1

    meta = SessionMeta(
        session_id=plan.session_id,
        role=plan.role,
        material=plan.material,
        placement_id=plan.placement_id,
        channel_names=list(sensor.channel_names),
        fbg_rate_hz=float(fbg_rate),
        camera_rate_hz=float(cfg.camera.rate_hz),
        motor_names=list(MOTOR_NAMES),
        seed=int(plan.seed),
        extra=_extra(plan, cfg, rig, clock),
    )
    stats = SessionStats(
        session_id=plan.session_id,
        role=plan.role,
        material=plan.material,
        placement_id=plan.placement_id,
        n_fbg=n_fbg,
        n_frames=len(frames),
        contact_fraction=float(contact.mean()) if n_fbg else 0.0,
        lost_peak_fraction=float(np.isnan(measured).mean()) if n_fbg else 0.0,
        max_penetration_m=float(pen[f_idx].max()) if n_fbg else 0.0,
        max_force_n=float(force[f_idx].max()) if n_fbg else 0.0,
        solves=len(times),
        newton_iterations=int(solved.iterations.sum()),
        solve_s=solve_s,
        render_s=render_s,
    )
    return Session(meta=meta, fbg=fbg, frames=frames, motors=motors, ground_truth=ground_truth), stats


def _render(
    plan: SessionPlan,
    cfg: SimConfig,
    rig: Rig,
    rng: np.random.Generator,
    pts_all: np.ndarray,
    shape_rows: np.ndarray,
    n_fbg: int,
    t_cam: np.ndarray,
    t0_ns: int,
    clock: dict[str, Any],
) -> pd.DataFrame:
    camera = Camera(cfg.camera, rig.rod.radius_m, rng)
    albedo = cfg.materials[plan.material].albedo
    scene_ns = t0_ns + np.round(t_cam * 1e9).astype(np.int64)
    # never drop the first frame: it anchors the clock formula
    keep = rng.random(len(t_cam)) >= cfg.camera.frame_drop_prob
    keep[:1] = True
    zero = np.zeros((1, 2))
    rows_t, rows_i, rows_d = [], [], []
    for i in np.flatnonzero(keep):
        k = n_fbg + i
        shapes = []
        if plan.obstacle is not None:
            shapes.append((plan.obstacle, albedo))
        elif shape_rows[k, 0, 0] != ABSENT:
            shapes.append((shape_from_row(shape_rows[k, 0]), albedo))
        img = camera.expose(camera.albedo(np.vstack([zero, pts_all[k]]), shapes), rng)
        rows_t.append(int(scene_ns[i]))
        rows_i.append(int(i))
        rows_d.append(camera.encode(img))
    scene = np.asarray(rows_t, dtype=np.int64)
    first = int(scene_ns[0]) if len(scene_ns) else 0
    stamp = scene + clock["offset_ns"] + np.round(clock["drift_ppm"] * 1e-6 * (scene - first)).astype(np.int64)
    return pd.DataFrame(
        {
            "t_ns": stamp,
            "frame_index": np.asarray(rows_i, dtype=np.int64),
            "encoding": [cfg.camera.encoding] * len(rows_d),
            "data": rows_d,
        }
    )


def _extra(plan: SessionPlan, cfg: SimConfig, rig: Rig, clock: dict[str, Any]) -> dict[str, Any]:
    cam = cfg.camera
    return {
        "camera_clock": clock,
        "simulator": "contactguard.rig",
        "sim_seed": int(cfg.seed),
        "obstacle": plan.obstacle.to_dict() if plan.obstacle is not None else None,
        "contact_bend_rad": plan.contact_bend_rad,
        "touches": [
            {"t_start_s": t.t_start_s, "s_m": t.s_m, "depth_m": t.depth_m, "radius_m": t.radius_m} for t in plan.touches
        ],
        # the lever arm turns the recorded cable strokes into the commanded bend (dataset.coverage)
        "cables": {"lever_arm_mm": cfg.cables.lever_arm_mm},
        "camera": {
            "width_px": cam.width_px,
            "height_px": cam.height_px,
            "px_per_mm": cam.px_per_mm,
            "base_px": list(cam.base_px),
            "mount_width_mm": cam.mount_width_mm,
            "cm_width_px": cfg.rod.outer_diameter_mm * cam.px_per_mm,
        },
        "fbg": {
            "fibre_angles_deg": list(cfg.fbg.fibre_angles_deg),
            "node_positions_mm": list(cfg.fbg.node_positions_mm),
            "base_wavelength_nm": [float(x) for x in rig.sensor.base_nm],
        },
    }


Writer = Callable[[Session, Path], None]


def writer_for(fmt: str) -> tuple[Writer, str]:
    """The session writer of ``fmt`` ("mcap" or "csv") and the file suffix it takes."""
    if fmt == "mcap":
        from contactguard.recordings import mcap_io

        return mcap_io.write_session, ".mcap"
    if fmt == "csv":
        from contactguard.recordings import csv_io

        return csv_io.write_session, ""
    raise ValueError(f"unknown recording format {fmt!r}; expected 'mcap' or 'csv'")


def _size(path: Path) -> int:
    if path.is_file():
        return path.stat().st_size
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def _write_one(plan: SessionPlan, cfg: SimConfig, rig: Rig, ordinal: int, out_dir: str, fmt: str) -> dict[str, Any]:
    session, stats = simulate_session(plan, cfg, rig, ordinal)
    write, suffix = writer_for(fmt)
    target = Path(out_dir) / f"{plan.session_id}{suffix}"
    t0 = time.process_time()
    write(session, target)
    stats.bytes = _size(target)
    out = stats.to_dict()
    out["write_s"] = time.process_time() - t0
    out["path"] = target.name
    return out


def _worker_init() -> None:
    # one thread per worker: the workers already fill the cores, and OpenCV's
    # thread pool on a busy machine costs more than it gains on 320x240 frames
    import cv2

    cv2.setNumThreads(1)


def generate(cfg: SimConfig, out_dir: Path, fmt: str = "mcap", workers: int | None = None) -> dict[str, Any]:
    """Simulate every session of ``cfg`` and write each into ``out_dir`` (which
    must exist) as ``fmt``; return the summary that ``reports/simulate.json`` holds."""
    writer_for(fmt)  # fail before any work on an unknown format or a missing writer
    t_start = time.perf_counter()
    rig = build_rig(cfg)  # compiles the kernel (or loads it from numba's cache) before the workers start
    plans = plan_sessions(cfg, rig)
    n_workers = max(1, min(workers or cfg.workers, len(plans)))
    # longest first, so two workers finish together
    jobs = sorted(enumerate(plans), key=lambda ip: -ip[1].duration_s)
    total_s = sum(p.duration_s for p in plans)
    done_s = 0.0
    results: list[dict[str, Any]] = []

    def finished(row: dict[str, Any], duration_s: float) -> None:
        nonlocal done_s
        results.append(row)
        done_s += duration_s
        log.info(
            "simulate: %d/%d sessions (%s), %.0f of %.0f s of recording, %.0f s elapsed",
            len(results), len(plans), row["session_id"], done_s, total_s, time.perf_counter() - t_start,
        )

    log.info("simulate: %d sessions (%.0f s of recording) on %d worker(s)", len(plans), total_s, n_workers)
    if n_workers == 1:
        for i, p in jobs:
            finished(_write_one(p, cfg, rig, i, str(out_dir), fmt), p.duration_s)
    else:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx, initializer=_worker_init) as pool:
            futures = {pool.submit(_write_one, p, cfg, rig, i, str(out_dir), fmt): p for i, p in jobs}
            for f in as_completed(futures):
                finished(f.result(), futures[f].duration_s)
    results.sort(key=lambda r: r["session_id"])
    return summarise(results, time.perf_counter() - t_start, n_workers, fmt)


def summarise(results: list[dict[str, Any]], wall_s: float, workers: int, fmt: str) -> dict[str, Any]:
    """Totals per role and material over the per-session results."""

    def total(rows: list[dict[str, Any]]) -> dict[str, Any]:
        n = sum(r["n_fbg"] for r in rows)
        return {
            "sessions": len(rows),
            "samples": n,
            "frames": sum(r["n_frames"] for r in rows),
            "contact_fraction": (sum(r["contact_fraction"] * r["n_fbg"] for r in rows) / n) if n else 0.0,
            "lost_peak_fraction": (sum(r["lost_peak_fraction"] * r["n_fbg"] for r in rows) / n) if n else 0.0,
            "max_penetration_m": max((r["max_penetration_m"] for r in rows), default=0.0),
            "bytes": sum(r["bytes"] for r in rows),
        }

    solves = sum(r["solves"] for r in results)
    solve_s = sum(r["solve_s"] for r in results)
    materials = sorted({r["material"] for r in results})
    return {
        "format": fmt,
        "workers": workers,
        "wall_s": wall_s,
        "offline_samples": sum(r["n_fbg"] for r in results if r["role"] == "offline"),
        "unseen_samples": sum(r["n_fbg"] for r in results if r["role"] == "unseen"),
        "frames": sum(r["n_frames"] for r in results),
        "bytes": sum(r["bytes"] for r in results),
        "solves": solves,
        "newton_iterations_per_solve": (sum(r["newton_iterations"] for r in results) / solves) if solves else 0.0,
        "solves_per_s": solves / solve_s if solve_s else 0.0,
        "render_s": sum(r["render_s"] for r in results),
        "solve_s": solve_s,
        "offline": total([r for r in results if r["role"] == "offline"]),
        "unseen": {m: total([r for r in results if r["role"] == "unseen" and r["material"] == m]) for m in materials
                   if any(r["role"] == "unseen" and r["material"] == m for r in results)},
        "sessions": results,
    }
