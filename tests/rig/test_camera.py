"""The overhead camera: what the vision stage will see, and the camera's clock."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from contactguard.rig.camera import Camera
from contactguard.rig.config import SimConfig
from contactguard.rig.geometry import rod_penetration
from contactguard.rig.scenarios import Rig
from contactguard.rig.simulator import simulate_session, solve_plan

from .conftest import obstacle_at_bend, sweep_plan

KERNEL = np.ones((3, 3), np.uint8)


def _regions(img: np.ndarray) -> tuple[int, np.ndarray]:
    """Dark objects on the light background, as the vision stage finds them."""
    _, binary = cv2.threshold(img, 100, 255, cv2.THRESH_BINARY_INV)
    binary = cv2.dilate(cv2.erode(binary, KERNEL), KERNEL)
    n, labels = cv2.connectedComponents(binary, connectivity=8)
    return n - 1, labels


def _frame(cfg: SimConfig, rig: Rig, points: np.ndarray, shape: object, seed: int = 0) -> np.ndarray:
    cam = Camera(cfg.camera, rig.rod.radius_m, np.random.default_rng(seed))
    albedo = cam.albedo(np.vstack([[0.0, 0.0], points]), [(shape, cfg.materials["abs"].albedo)])
    data = cam.encode(cam.expose(albedo, np.random.default_rng(seed)))
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE)
    assert img.shape == (cfg.camera.height_px, cfg.camera.width_px)
    return img


def test_contact_is_one_region_and_clear_is_two(cfg: SimConfig, rig: Rig) -> None:
    obstacle = obstacle_at_bend(rig, 40.0)
    times = np.arange(0.0, 4.0, 0.01)
    solved = solve_plan(sweep_plan(obstacle, "abs", 70.0), cfg, rig, times)
    touching = int(np.argmax(solved.force_n))
    assert solved.force_n[touching] > 0
    # clear: at least 2 mm between the tube and the obstacle
    far = [i for i in range(len(times)) if rod_penetration(np.vstack([[0, 0], solved.points_m[i]]), rig.rod.radius_m + 2e-3, obstacle) == 0]
    assert far, "the sweep never left the obstacle by 2 mm"
    clear = far[len(far) // 2]
    for seed in range(3):
        n_touch, _ = _regions(_frame(cfg, rig, solved.points_m[touching], obstacle, seed))
        n_clear, labels = _regions(_frame(cfg, rig, solved.points_m[clear], obstacle, seed))
        assert n_touch == 1
        assert n_clear == 2
    # the CM's component is anchored at the mount, at the documented pixel
    bx = int(cfg.camera.base_px[0])
    base_label = labels[cfg.camera.height_px - 1, bx]
    tip_px = Camera(cfg.camera, rig.rod.radius_m, np.random.default_rng(0)).to_px(solved.points_m[clear][-1:])[0]
    assert base_label != 0
    assert labels[int(round(tip_px[1])), int(round(tip_px[0]))] == base_label


def test_grey_levels_are_as_documented(cfg: SimConfig, rig: Rig) -> None:
    straight = rig.free_points_m[int(np.argmin(np.abs(rig.free_bend_rad)))]
    obstacle = obstacle_at_bend(rig, 40.0)
    img = _frame(cfg, rig, straight, obstacle)
    bx, by = (int(v) for v in cfg.camera.base_px)
    mid = by - int(0.5 * cfg.rod.length_mm * cfg.camera.px_per_mm)
    cm_edge = img[mid, bx - 6]  # off the highlight, inside the 18 px tube
    background = img[20, 20]
    assert 30 < cm_edge < 80
    assert 140 < background < 230
    # the CM is its true 6 mm width: 18 px at 3 px/mm
    row = img[mid] < 100
    assert abs(int(row.sum()) - round(cfg.rod.outer_diameter_mm * cfg.camera.px_per_mm)) <= 2


def test_camera_clock_follows_the_documented_formula(cfg: SimConfig, rig: Rig) -> None:
    plan = sweep_plan(obstacle_at_bend(rig, 40.0), "abs", 60.0, duration_s=3.0)
    session, _ = simulate_session(plan, cfg, rig)
    clock = session.meta.extra["camera_clock"]
    assert set(clock) == {"offset_ns", "drift_ppm"}
    assert 1e6 < abs(clock["offset_ns"]) < 2e8 and 1.0 < abs(clock["drift_ppm"]) < 500.0
    frames = session.frames
    # scene times are the camera's exposures at 30 Hz; recover them and check the stamps exactly
    first_scene = int(frames.t_ns.iloc[0]) - clock["offset_ns"]
    period = 1e9 / cfg.camera.rate_hz
    phase = first_scene - int(session.fbg.t_ns.iloc[0])
    assert 0 <= phase < period
    scene = first_scene + np.round(frames.frame_index.to_numpy() * period).astype(np.int64)
    expected = scene + clock["offset_ns"] + np.round(clock["drift_ppm"] * 1e-6 * (scene - first_scene)).astype(np.int64)
    assert np.abs(frames.t_ns.to_numpy() - expected).max() <= 1
    assert (np.diff(frames.t_ns.to_numpy()) > 0).all()
    assert set(frames.encoding) == {cfg.camera.encoding}


@pytest.mark.parametrize("encoding", ["png", "jpeg"])
def test_frames_decode_in_either_encoding(cfg: SimConfig, rig: Rig, encoding: str) -> None:
    camera = cfg.camera.model_copy(update={"encoding": encoding})
    cam = Camera(camera, rig.rod.radius_m, np.random.default_rng(0))
    straight = rig.free_points_m[int(np.argmin(np.abs(rig.free_bend_rad)))]
    data = cam.encode(cam.expose(cam.albedo(np.vstack([[0, 0], straight]), []), np.random.default_rng(0)))
    assert data.startswith(b"\x89PNG" if encoding == "png" else b"\xff\xd8")
    assert cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_GRAYSCALE).shape == (240, 320)


def _coverage_px(cam: Camera, shapes: list, albedo: float) -> float:
    """Pixels' worth of ``shapes`` in the reflectance image (an edge pixel counts by its grey)."""
    nothing = np.array([[0.0, 0.0], [0.0, 1e-4]])  # a CM hidden in the mount
    empty = cam.albedo(nothing, []).astype(np.float64)
    img = cam.albedo(nothing, [(s, albedo) for s in shapes]).astype(np.float64)
    return float(((empty - img) / (255.0 - round(255 * albedo))).sum())


def test_shapes_are_drawn_at_their_true_size(cfg: SimConfig, rig: Rig) -> None:
    """The vision stage's agreement with the simulator's contacts is only
    meaningful if a gap of g mm in the scene is a gap of 3g px in the image:
    every outline lands within 0.1 px of the geometry, on average over its
    length, wherever it falls between pixel centres."""
    from contactguard.rig.geometry import Capsule, RoundedBox

    cam = Camera(cfg.camera, rig.rod.radius_m, np.random.default_rng(0))
    k = cfg.camera.px_per_mm * 1e3
    rng = np.random.default_rng(7)
    for _ in range(5):
        dx, dy = rng.uniform(0.0, 1.0 / k, 2)
        r = rng.uniform(4.5e-3, 7e-3)
        capsule = Capsule((0.01 + dx, 0.04 + dy), (0.02 + dx, 0.05 + dy), r)
        length = np.hypot(0.01, 0.01)
        area, perimeter = np.pi * r * r + 2 * r * length, 2 * np.pi * r + 2 * length
        offset = (_coverage_px(cam, [capsule], 0.25) - area * k * k) / (perimeter * k)
        assert abs(offset) < 0.1, f"capsule outline {offset:+.3f} px off"

        hx, hy, rr = 6e-3, 4e-3, 2e-3
        box = RoundedBox((-0.02 + dx, 0.04 + dy), (hx, hy), rng.uniform(0.0, np.pi), rr)
        area = 4 * hx * hy - (4 - np.pi) * rr * rr
        perimeter = 4 * (hx - rr) + 4 * (hy - rr) + 2 * np.pi * rr
        offset = (_coverage_px(cam, [box], 0.33) - area * k * k) / (perimeter * k)
        assert abs(offset) < 0.1, f"rounded box outline {offset:+.3f} px off"

    # the CM (its highlight given the tube's albedo so only the outline counts)
    plain = cfg.camera.model_copy(update={"cm_highlight_albedo": cfg.camera.cm_albedo})
    cam = Camera(plain, rig.rod.radius_m, np.random.default_rng(0))
    straight = rig.free_points_m[int(np.argmin(np.abs(rig.free_bend_rad)))]
    img = cam.albedo(np.vstack([[0.0, 0.0], straight]), []).astype(np.float64)
    tube = round(255 * plain.cm_albedo)
    for y in (120, 150, 180):
        width = ((255.0 - img[y]) / (255.0 - tube)).sum()
        assert abs(width - cfg.rod.outer_diameter_mm * cfg.camera.px_per_mm) < 0.1
