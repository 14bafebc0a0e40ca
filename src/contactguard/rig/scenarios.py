"""What happens in each session: where the obstacle is, how the operator
drives the CM, where and how a hand touches it.

Like the paper's experiments: the offline set is one oval hard obstacle at
``sim.placements`` random places, the CM driven back and forth into it (hits
with varied overdrive, near misses, sweeps to the far side, varied speeds and
pauses); the unseen set is soft gelatin, sponge foam, the hard obstacle at new
places, and a hand touching along the body.

Beyond the paper, ``sim.offline_probe_sessions`` adds offline sessions in which
a rigid stylus of the offline material presses on the held CM from either
side. A CM bending into a fixed obstacle always meets it with the inner
(concave) side of its bend; only a moving object presses on the outer side,
and without such contacts in the offline data no model learns them
(docs/evaluation.md, analysis/hand_touches.py).

``sim.offline_free_sessions`` adds offline sessions of free sweeps with the
obstacle removed: strokes over the whole bend range on both sides (to
``sim.drive.max_bend_deg``) at the drive's speeds, with holds. Against a fixed
obstacle the large bends on its side are almost always in contact, so without
them a per-sample model partly learns "a large bend means contact"; the sweeps
put free motion into every bend at which any contact occurs
(reports/coverage.md, docs/rig.md).

Everything is drawn from seeds: the rig's constants from ``sim.seed``, each
session from its own seed derived from ``sim.seed`` and the session's role,
material and index (so adding placements leaves the first ones unchanged).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field

import numpy as np

from contactguard.rig.config import SimConfig
from contactguard.rig.fbg import FbgSensor, build_sensor
from contactguard.rig.geometry import Capsule, RoundedBox, Shape, translated
from contactguard.rig.kernel import ABSENT, solve_sequence
from contactguard.rig.mechanics import Rod, build_rod

_RIG_STREAM = 0x5219
_PLACE_STREAM = 0x91ACE


@dataclass(frozen=True)
class Rig:
    """One physical rig: its CM, its sensor, and the CM's free bending."""

    rod: Rod
    sensor: FbgSensor
    # free (contact-less) shapes for commanded bends free_bend_rad (K,): points (K, N+1, 2)
    free_bend_rad: np.ndarray
    free_points_m: np.ndarray


def build_rig(cfg: SimConfig) -> Rig:
    """The rig of ``cfg`` (deterministic for ``sim.seed``)."""
    rng = np.random.default_rng([cfg.seed, _RIG_STREAM])
    rod = build_rod(cfg, rng)
    sensor = build_sensor(cfg.fbg, rod, rng)
    step = np.deg2rad(0.5)
    top = np.deg2rad(cfg.drive.max_bend_deg + 30.0)
    bends = np.arange(-top, top + step / 2, step)
    pts = np.empty((len(bends), rod.n_joints + 1, 2))
    zero = int(np.argmin(np.abs(bends)))
    no_contact = np.zeros((1, 2))
    # two sweeps out from straight, each warm-started along the way
    for sweep in (np.arange(zero, len(bends)), np.arange(zero, -1, -1)):
        strokes = np.stack(rod.strokes_m(bends[sweep]), axis=1)
        shapes = np.full((len(sweep), 1, 8), ABSENT)
        out = solve_sequence(
            rod.stiffness_n_m_per_rad, rod.rest_angle_rad, rod.piece_length_m, rod.base_angle_rad, rod.radius_m,
            rod.lever_arm_m, rod.cable_stiffness_n_per_m, rod.max_tension_n, rod.capstan_mu,
            cfg.solver.tol_rad, cfg.solver.max_iter, np.arange(len(sweep), dtype=float), strokes, shapes,
            no_contact, np.ones(1), np.zeros(rod.n_joints),
        )
        pts[sweep] = out[1]
    return Rig(rod=rod, sensor=sensor, free_bend_rad=bends, free_points_m=pts)


def session_seed(sim_seed: int, role: str, material: str, index: int) -> int:
    """The seed of one session (a 32-bit integer, recorded in its metadata)."""
    key = [sim_seed, zlib.crc32(role.encode()), zlib.crc32(material.encode()), index]
    return int(np.random.SeedSequence(key).generate_state(1)[0])


@dataclass(frozen=True)
class Stroke:
    """One move of the commanded bend: to ``target_rad`` at ``speed_rad_s``, then hold ``hold_s``."""

    target_rad: float
    speed_rad_s: float
    hold_s: float
    kind: str  # "hit", "near_miss", "far_side", "rest", "hold", "sweep"


@dataclass(frozen=True)
class Touch:
    """A hand touching the CM: the finger (a capsule of ``radius_m``) moves along
    ``direction`` (unit, from the CM outward) to ``depth_m`` past the free
    surface, between ``t_start_s`` and ``t_end_s``."""

    t_start_s: float
    approach_s: float
    press_s: float
    surface_m: tuple[float, float]  # point on the free rod's surface
    direction: tuple[float, float]
    radius_m: float
    depth_m: float
    s_m: float

    @property
    def t_end_s(self) -> float:
        return self.t_start_s + 2 * self.approach_s + self.press_s


@dataclass(frozen=True)
class SessionPlan:
    """Everything that happens in one session (picklable, for worker processes)."""

    session_id: str
    role: str
    material: str
    placement_id: str
    index: int
    seed: int
    duration_s: float
    obstacle: Shape | None
    strokes: tuple[Stroke, ...]
    touches: tuple[Touch, ...] = ()
    contact_bend_rad: float | None = None
    info: dict[str, object] = field(default_factory=dict)


def _first_contact(rig: Rig, shape: Shape, side: float) -> tuple[float | None, float]:
    """Smallest commanded bend on ``side`` (+1/-1) at which the free CM
    touches ``shape`` (rad, or None), and the arc length of that touch (m)."""
    bends = rig.free_bend_rad
    sel = np.flatnonzero(np.sign(bends) == side)
    sel = sel[np.argsort(np.abs(bends[sel]))]
    pts = rig.free_points_m[sel]
    sd, _ = shape.signed_distance(pts.reshape(-1, 2))
    sd = sd.reshape(len(sel), -1) - rig.rod.radius_m
    hit = np.flatnonzero(sd.min(axis=1) < 0)
    if not hit.size:
        return None, float("nan")
    k = hit[0]
    return float(bends[sel[k]]), float(rig.rod.point_s_m[int(np.argmin(sd[k]))])


def _clearance(shape: Shape, outline: np.ndarray) -> float:
    """Smallest signed distance (m) from ``shape`` to the polygon ``outline`` (densely sampled)."""
    closed = np.vstack([outline, outline[:1]])
    t = np.linspace(0, 1, 20, endpoint=False)
    pts = (closed[:-1, None, :] + t[None, :, None] * np.diff(closed, axis=0)[:, None, :]).reshape(-1, 2)
    return float(shape.signed_distance(pts)[0].min())


def _in_view(shape: Shape, cfg: SimConfig, margin_m: float) -> bool:
    cam = cfg.camera
    k = cam.px_per_mm * 1e3
    x_lo, x_hi = -cam.base_px[0] / k + margin_m, (cam.width_px - cam.base_px[0]) / k - margin_m
    y_lo, y_hi = -(cam.height_px - cam.base_px[1]) / k + margin_m, cam.base_px[1] / k - margin_m
    if isinstance(shape, Capsule):
        pts, r = np.array([shape.a, shape.b]), shape.radius_m
    else:
        pts, r = shape.corners(), 0.0
    return bool(
        (pts[:, 0] - r >= x_lo).all() and (pts[:, 0] + r <= x_hi).all()
        and (pts[:, 1] - r >= y_lo).all() and (pts[:, 1] + r <= y_hi).all()
    )


def mount_outline_m(cfg: SimConfig) -> np.ndarray:
    """The base mount's corners (4, 2) in world metres (down to the image's bottom edge)."""
    cam = cfg.camera
    depth = (cam.height_px - cam.base_px[1]) / (cam.px_per_mm * 1e3)
    half = cam.mount_width_mm * 0.5e-3
    return np.array([[-half, 0.0], [half, 0.0], [half, -depth], [-half, -depth]])


def _draw_shape(material: str, rng: np.random.Generator) -> Shape:
    """A shape of ``material`` centred at the origin (its size and turn drawn)."""
    turn = rng.uniform(0, np.pi)
    if material == "abs":  # the paper's random-sized 3D-printed oval
        radius = rng.uniform(4.5e-3, 7.0e-3)
        half = rng.uniform(2.0e-3, 7.0e-3)
        d = half * np.array([np.cos(turn), np.sin(turn)])
        return Capsule((-d[0], -d[1]), (d[0], d[1]), radius)
    if material == "gelatin":  # a cast phantom block with rounded edges
        return RoundedBox((0.0, 0.0), (rng.uniform(7e-3, 12e-3), rng.uniform(6e-3, 9e-3)), turn, 3.0e-3)
    if material == "foam":  # a cut sponge block
        return RoundedBox((0.0, 0.0), (rng.uniform(8e-3, 13e-3), rng.uniform(6e-3, 10e-3)), turn, 1.5e-3)
    # any other material a lab names: an oval like the offline one
    return _draw_shape("abs", rng)


def _centre(shape: Shape) -> np.ndarray:
    if isinstance(shape, Capsule):
        return 0.5 * (np.asarray(shape.a) + np.asarray(shape.b))
    return np.asarray(shape.centre)


def place_obstacle(
    cfg: SimConfig, rig: Rig, material: str, rng: np.random.Generator, avoid: list[np.ndarray] | None = None
) -> tuple[Shape, float, float, float | None]:
    """A random place for an obstacle of ``material`` that the CM can hit.

    Returns the shape, the commanded bend of first contact (rad, signed: the
    side), the arc length there (m), and the far-side bend at which the CM
    would touch it (rad, or None). Rejects places that touch the straight
    CM or the mount, leave the image, are touched only near the base, or lie
    within 6 mm of a centre in ``avoid``.
    """
    rod = rig.rod
    mount = mount_outline_m(cfg)
    max_bend = np.deg2rad(cfg.drive.max_bend_deg)
    for _ in range(2000):
        shape = _draw_shape(material, rng)
        side = float(rng.choice([-1.0, 1.0]))
        aim = np.deg2rad(rng.uniform(20.0, 70.0))
        s_frac = rng.uniform(0.5, 1.0)
        k = int(np.argmin(np.abs(rig.free_bend_rad - side * aim)))
        pts = rig.free_points_m[k]
        i = min(int(round(s_frac * (len(pts) - 1))), len(pts) - 1)
        tangent = pts[i] - pts[max(i - 1, 0)]
        tangent /= np.hypot(*tangent)
        # a positive bend turns the CM counter-clockwise: it sweeps toward +normal
        normal = side * np.array([-tangent[1], tangent[0]])
        # push the shape out along the normal until it clears the rod there, then a little more
        probe = pts[i] + normal * rod.radius_m
        lo, hi = 0.0, 0.05
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            trial = translated(shape, *(probe + normal * mid))
            if trial.signed_distance(probe[None, :])[0][0] < 0:
                lo = mid
            else:
                hi = mid
        shape = translated(shape, *(probe + normal * (hi + rng.uniform(0.2e-3, 1.0e-3))))
        if _clearance(shape, mount) < 3e-3 or not _in_view(shape, cfg, 1.5e-3):
            continue
        sd_straight = shape.signed_distance(rig.free_points_m[int(np.argmin(np.abs(rig.free_bend_rad)))])[0]
        if sd_straight.min() - rod.radius_m < 2e-3:
            continue
        bend, s_hit = _first_contact(rig, shape, side)
        if bend is None or not np.deg2rad(12.0) <= abs(bend) <= max_bend - np.deg2rad(10.0):
            continue
        if s_hit < 0.4 * rod.length_m:
            continue
        if avoid and min(float(np.hypot(*(_centre(shape) - c))) for c in avoid) < 6e-3:
            continue
        far, _ = _first_contact(rig, shape, -side)
        return shape, bend, s_hit, far
    raise RuntimeError(f"no place found for a {material} obstacle in 2000 tries; enlarge the camera view (sim.camera)")


def plan_strokes(cfg: SimConfig, duration_s: float, contact_bend_rad: float, far_bend_rad: float | None,
                 rng: np.random.Generator) -> tuple[Stroke, ...]:
    """The operator's strokes against an obstacle first touched at ``contact_bend_rad`` (signed)."""
    d = cfg.drive
    side = float(np.sign(contact_bend_rad))
    hit_at = abs(contact_bend_rad)
    max_bend = np.deg2rad(d.max_bend_deg)
    far_top = np.deg2rad(d.far_side_deg[1])
    if far_bend_rad is not None:
        far_top = min(far_top, abs(far_bend_rad) - np.deg2rad(5.0))
    far_lo = min(np.deg2rad(d.far_side_deg[0]), 0.5 * far_top)
    strokes: list[Stroke] = [Stroke(0.0, np.deg2rad(20.0), rng.uniform(0.5, 1.5), "rest")]
    t = 0.0
    position = 0.0
    while t < duration_s:
        u = rng.random()
        if u < d.p_hit:
            kind, target = "hit", side * min(hit_at + np.deg2rad(rng.uniform(*d.overdrive_deg)), max_bend)
        elif u < d.p_hit + d.p_near_miss:
            kind, target = "near_miss", side * hit_at * rng.uniform(0.5, 0.95)
        else:
            kind, target = "far_side", -side * rng.uniform(far_lo, far_top)
        for tgt, knd in ((target, kind), (np.deg2rad(rng.uniform(-5.0, 5.0)), "rest")):
            speed = np.deg2rad(rng.uniform(*d.speed_deg_s))
            hold = rng.uniform(*d.pause_s)
            strokes.append(Stroke(float(tgt), float(speed), float(hold), knd))
            t += abs(tgt - position) / speed * (np.pi / 2) + hold
            position = tgt
    return tuple(strokes)


def plan_hand(
    cfg: SimConfig,
    rig: Rig,
    duration_s: float,
    rng: np.random.Generator,
    radius_mm: tuple[float, float] = (7.0, 9.0),
    depth_mm: tuple[float, float] = (1.5, 6.0),
) -> tuple[tuple[Stroke, ...], tuple[Touch, ...]]:
    """Holds of the CM at random bends, and a finger (or a stylus, of
    ``radius_mm``) touching it along its body from either side during each
    hold, pressed ``depth_mm`` past the free surface."""
    rod = rig.rod
    mount = mount_outline_m(cfg)
    strokes: list[Stroke] = [Stroke(0.0, np.deg2rad(20.0), 0.5, "rest")]
    touches: list[Touch] = []
    t, position = 0.5, 0.0
    while t < duration_s:
        target = np.deg2rad(rng.uniform(-40.0, 40.0))
        speed = np.deg2rad(rng.uniform(10.0, 30.0))
        t += abs(target - position) / speed * (np.pi / 2)
        position = target
        k = int(np.argmin(np.abs(rig.free_bend_rad - target)))
        pts = rig.free_points_m[k]
        for _ in range(200):
            i = int(rng.integers(int(0.35 * len(pts)), len(pts) - 1))
            tangent = pts[i + 1] - pts[i - 1]
            tangent /= np.hypot(*tangent)
            direction = float(rng.choice([-1.0, 1.0])) * np.array([-tangent[1], tangent[0]])
            surface = pts[i] + direction * rod.radius_m
            radius = rng.uniform(radius_mm[0] * 1e-3, radius_mm[1] * 1e-3)
            far = surface + direction * (radius + 0.025)
            finger = Capsule(tuple(far), tuple(far + direction * 0.12), radius)
            pressed = translated(finger, *(-direction * (0.025 + 0.006)))
            if _clearance(pressed, mount) > 2e-3 and _clearance(finger, mount) > 2e-3:
                break
        else:
            raise RuntimeError("no hand touch clear of the mount in 200 tries; check sim.camera.base_px")
        lead = rng.uniform(0.3, 1.0)
        touch = Touch(
            t_start_s=t + lead,
            approach_s=0.025 / rng.uniform(0.03, 0.08),
            press_s=rng.uniform(0.5, 3.0),
            surface_m=(float(surface[0]), float(surface[1])),
            direction=(float(direction[0]), float(direction[1])),
            radius_m=float(radius),
            depth_m=float(rng.uniform(depth_mm[0] * 1e-3, depth_mm[1] * 1e-3)),
            s_m=float(rod.point_s_m[i]),
        )
        touches.append(touch)
        hold = touch.t_end_s - t + rng.uniform(0.3, 1.5)
        strokes.append(Stroke(float(target), float(speed), float(hold), "hold"))
        t += hold
    return tuple(strokes), tuple(touches)


def plan_free_sweeps(cfg: SimConfig, duration_s: float, rng: np.random.Generator,
                     bin_deg: float = 5.0) -> tuple[Stroke, ...]:
    """Strokes of a session with no obstacle: first to ``+max_bend_deg`` and
    ``-max_bend_deg``, then from target to target through the bend range, each
    target drawn inside a ``bin_deg`` bin of a shuffled round of every bin on
    both sides (so the holds, too, spread over every bin), at the drive's
    speeds and pauses, until ``duration_s``."""
    d = cfg.drive
    max_bend = np.deg2rad(d.max_bend_deg)
    edges = np.deg2rad(np.arange(0.0, d.max_bend_deg, bin_deg))
    bins = [(side, lo, min(lo + np.deg2rad(bin_deg), max_bend)) for side in (1.0, -1.0) for lo in edges]
    strokes: list[Stroke] = [Stroke(0.0, np.deg2rad(20.0), rng.uniform(0.5, 1.5), "rest")]
    targets = [max_bend, -max_bend]
    t, position = 0.0, 0.0
    while t < duration_s:
        if not targets:
            targets = [side * rng.uniform(lo, hi) for side, lo, hi in (bins[i] for i in rng.permutation(len(bins)))]
        target = targets.pop(0)
        speed = np.deg2rad(rng.uniform(*d.speed_deg_s))
        hold = rng.uniform(*d.pause_s)
        strokes.append(Stroke(float(target), float(speed), float(hold), "sweep"))
        t += abs(target - position) / speed * (np.pi / 2) + hold
        position = target
    strokes.append(Stroke(0.0, np.deg2rad(rng.uniform(*d.speed_deg_s)), 0.0, "rest"))
    return tuple(strokes)


def touch_side(rig: Rig, touch: Touch, bend_rad: float) -> str:
    """``inner`` when ``touch`` presses on the concave side of the free CM bent
    to ``bend_rad`` (as every fixed obstacle does), ``outer`` on the convex side."""
    k = int(np.argmin(np.abs(rig.free_bend_rad - bend_rad)))
    pts = rig.free_points_m[k]
    i = int(np.clip(np.argmin(np.abs(rig.rod.point_s_m - touch.s_m)), 1, len(pts) - 2))
    tangent = pts[i + 1] - pts[i - 1]
    left = np.array([-tangent[1], tangent[0]])  # a positive bend curls toward the left normal
    finger_left = float(np.dot(left, touch.direction)) > 0
    return "inner" if finger_left == (bend_rad > 0) else "outer"


def touches_with_bends(plan: SessionPlan) -> list[tuple[Touch, float]]:
    """Each touch of a touch session with the bend the CM is held at meanwhile."""
    holds = [s for s in plan.strokes if s.kind == "hold"]
    return [(t, s.target_rad) for s, t in zip(holds, plan.touches, strict=False)]


def plan_sessions(cfg: SimConfig, rig: Rig) -> list[SessionPlan]:
    """Every session of the dataset: ``sim.placements`` offline, the unseen
    sets, then the offline probe sessions, then the offline free-sweep sessions
    (each group after the others, so adding one moves no earlier session)."""
    plans: list[SessionPlan] = []
    offline_centres: list[np.ndarray] = []
    for i in range(cfg.placements):
        seed = session_seed(cfg.seed, "offline", cfg.offline_material, i)
        rng = np.random.default_rng([seed, _PLACE_STREAM])
        shape, bend, s_hit, far = place_obstacle(cfg, rig, cfg.offline_material, rng)
        offline_centres.append(_centre(shape))
        plans.append(
            SessionPlan(
                session_id=f"sim-offline-{cfg.offline_material}-p{i}",
                role="offline", material=cfg.offline_material, placement_id=f"p{i}", index=i, seed=seed,
                duration_s=cfg.offline_duration_s, obstacle=shape,
                strokes=plan_strokes(cfg, cfg.offline_duration_s, bend, far, rng),
                contact_bend_rad=bend, info={"contact_s_m": s_hit},
            )
        )
    for group in cfg.unseen:
        for i in range(group.count):
            seed = session_seed(cfg.seed, "unseen", group.material, i)
            rng = np.random.default_rng([seed, _PLACE_STREAM])
            pid = f"u-{group.material}-{i}"
            sid = f"sim-unseen-{group.material}-{i}"
            if group.material == "hand":
                strokes, touches = plan_hand(cfg, rig, group.duration_s, rng)
                plans.append(SessionPlan(sid, "unseen", "hand", pid, i, seed, group.duration_s, None, strokes, touches))
                continue
            shape, bend, s_hit, far = place_obstacle(cfg, rig, group.material, rng, avoid=offline_centres)
            plans.append(
                SessionPlan(
                    sid, "unseen", group.material, pid, i, seed, group.duration_s, shape,
                    plan_strokes(cfg, group.duration_s, bend, far, rng),
                    contact_bend_rad=bend, info={"contact_s_m": s_hit},
                )
            )
    # last, so that adding them leaves every other session where it was on the device clock
    for i in range(cfg.offline_probe_sessions):
        seed = session_seed(cfg.seed, "offline-probe", cfg.offline_material, i)
        rng = np.random.default_rng([seed, _PLACE_STREAM])
        # a stylus about as thick as the offline oval (4.5 to 7 mm radius), pressed
        # 0.5 to 2.5 mm: contact forces of median 1.2 N, up to 6.5 N, near the
        # 0.6-0.9 N median (up to 1.9 N) of the fixed oval; pressed 1.5 to 6 mm
        # like the soft hand, the rigid stylus reached 20 N
        strokes, touches = plan_hand(cfg, rig, cfg.offline_duration_s, rng, radius_mm=(4.5, 7.0), depth_mm=(0.5, 2.5))
        plans.append(
            SessionPlan(
                f"sim-offline-{cfg.offline_material}-probe{i}", "offline", cfg.offline_material, f"probe{i}", i, seed,
                cfg.offline_duration_s, None, strokes, touches,
            )
        )
    for i in range(cfg.offline_free_sessions):
        seed = session_seed(cfg.seed, "offline-free", cfg.offline_material, i)
        rng = np.random.default_rng([seed, _PLACE_STREAM])
        plans.append(
            SessionPlan(
                f"sim-offline-{cfg.offline_material}-free{i}", "offline", cfg.offline_material, f"free{i}", i, seed,
                cfg.offline_free_duration_s, None, plan_free_sweeps(cfg, cfg.offline_free_duration_s, rng),
            )
        )
    return plans


def command_profile(strokes: tuple[Stroke, ...], t_s: np.ndarray) -> np.ndarray:
    """The commanded bend (rad) at times ``t_s`` (sorted): each stroke an
    S-curve (half cosine, peak speed pi/2 x its mean) to its target, then a hold."""
    knots_t = [0.0]
    knots_v = [0.0]
    for st in strokes:
        start = knots_v[-1]
        move = abs(st.target_rad - start) / st.speed_rad_s * (np.pi / 2) if st.speed_rad_s > 0 else 0.0
        knots_t += [knots_t[-1] + move, knots_t[-1] + move + st.hold_s]
        knots_v += [st.target_rad, st.target_rad]
    kt, kv = np.asarray(knots_t), np.asarray(knots_v)
    seg = np.clip(np.searchsorted(kt, t_s, side="right") - 1, 0, len(kt) - 2)
    span = kt[seg + 1] - kt[seg]
    frac = np.where(span > 0, (t_s - kt[seg]) / np.where(span > 0, span, 1.0), 1.0)
    frac = np.clip(frac, 0.0, 1.0)
    ease = 0.5 - 0.5 * np.cos(np.pi * frac)
    out = kv[seg] + (kv[seg + 1] - kv[seg]) * ease
    return np.where(t_s >= kt[-1], kv[-1], out)


def finger_at(touch: Touch, t_s: float) -> Capsule | None:
    """The finger of ``touch`` at time ``t_s``, or None when it is away."""
    if not touch.t_start_s <= t_s <= touch.t_end_s:
        return None
    travel = 0.025 + touch.depth_m
    tau = t_s - touch.t_start_s
    a, p = touch.approach_s, touch.press_s
    if tau < a:
        x = travel * (0.5 - 0.5 * np.cos(np.pi * tau / a))
    elif tau < a + p:
        # physiological tremor: ~0.1 mm at 9 Hz
        x = travel + 1e-4 * np.sin(2 * np.pi * 9.0 * (tau - a))
    else:
        x = travel * (0.5 + 0.5 * np.cos(np.pi * (tau - a - p) / a))
    d = np.asarray(touch.direction)
    tip = np.asarray(touch.surface_m) + d * (touch.radius_m + 0.025 - x)
    return Capsule((float(tip[0]), float(tip[1])), (float(tip[0] + d[0] * 0.12), float(tip[1] + d[1] * 0.12)), touch.radius_m)
