"""The collision rule on frames drawn with OpenCV: the CM alone is never a
collision, the CM touching an obstacle always is, the contact is where they meet."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from contactguard.config import load_params
from support import vision as sy
from contactguard.vision.config import VisionConfig
from contactguard.vision.segment import Segmenter

ROOT = Path(__file__).resolve().parents[2]
RIGHT = sy.Oval(228, 128, 22, 15, 30)
LEFT = sy.Oval(70, 110, 18, 26)


@pytest.fixture(scope="module")
def cfg() -> VisionConfig:
    # the shipped configuration: the synthetic frames follow the simulator's camera
    return load_params(ROOT / "params.yaml").vision


def test_cm_alone_is_never_a_collision_at_any_bend(cfg: VisionConfig) -> None:
    seg = Segmenter.from_config(cfg)
    scene = sy.Scene()
    rng = np.random.default_rng(1)
    for bend in np.linspace(-1.7, 1.7, 35):
        lab = seg.label(sy.draw(scene, bend, rng))
        assert lab.valid and not lab.collision, bend
        assert lab.n_components == 1
        assert lab.cm_only_area_px == lab.cm_area_px


def test_the_wide_mount_is_excluded_by_base_exclusion(cfg: VisionConfig) -> None:
    # given the mount (48 px wide) is part of the CM's component
    grey = sy.draw(sy.Scene(), 0.3, np.random.default_rng(2))
    # then without the exclusion its own width looks like an obstacle, with it not
    assert Segmenter.from_config(cfg.model_copy(update={"base_exclusion_px": 0})).label(grey).collision
    assert not Segmenter.from_config(cfg).label(grey).collision


def test_labels_match_the_drawn_geometry_over_a_sweep(cfg: VisionConfig) -> None:
    seg = Segmenter.from_config(cfg)
    scene = sy.Scene(obstacles=(RIGHT, LEFT))
    dist = sy.obstacle_distances(scene)
    rng = np.random.default_rng(3)
    bends = np.linspace(-1.7, 1.7, 241)
    gaps = np.array([sy.signed_gap_px(scene, b, dist) for b in bends])
    labels = [seg.label(sy.draw(scene, b, rng)) for b in bends]
    got = np.array([lab.collision for lab in labels])
    assert all(lab.valid for lab in labels)
    assert (gaps <= 0).sum() > 20 and (gaps > 0).sum() > 100  # both classes are exercised
    # exact wherever the rod is clear of the obstacle by 2 px or more, or inside it
    clear = gaps >= 2
    touching = gaps <= 0
    assert not got[clear].any()
    assert got[touching].all()
    # within 2 px of touching, blur may close the gap: at most that band disagrees
    assert np.mean(got == (gaps <= 0)) >= 0.93


def test_separate_obstacles_are_counted_and_merged_one_is_not(cfg: VisionConfig) -> None:
    seg = Segmenter.from_config(cfg)
    scene = sy.Scene(obstacles=(RIGHT, LEFT))
    rng = np.random.default_rng(4)
    clear = seg.label(sy.draw(scene, 0.0, rng))
    assert (clear.collision, clear.n_components) == (False, 3)
    hit = seg.label(sy.draw(scene, 1.3, rng))
    assert sy.signed_gap_px(scene, 1.3) < -2
    assert (hit.collision, hit.n_components) == (True, 2)
    assert hit.cm_area_px > hit.cm_only_area_px + 500  # the obstacle's pixels are in the CM's region


@pytest.mark.parametrize("bend", [0.85, 0.9, 1.7])  # 4, 6 and 5 px deep, tip and side
def test_contact_point_lies_where_rod_and_obstacle_overlap(cfg: VisionConfig, bend: float) -> None:
    seg = Segmenter.from_config(cfg)
    scene = sy.Scene(obstacles=(RIGHT,))
    lab = seg.label(sy.draw(scene, bend, np.random.default_rng(5)))
    rod = sy.rod_mask(scene, bend) > 0
    overlap = rod & (sy.obstacle_mask(scene) > 0)
    ys, xs = np.nonzero(overlap)
    assert lab.collision
    # the contact point is where the visible CM enters the merged region: on the
    # rod, within a rod's width (18 px) of the obstacle, near the overlap
    cx, cy = int(round(lab.contact_x_px)), int(round(lab.contact_y_px))
    assert rod[cy - 3 : cy + 4, cx - 3 : cx + 4].any()
    to_obstacle = sy.obstacle_distances(scene)[0]
    assert to_obstacle[cy, cx] < 18
    assert np.hypot(lab.contact_x_px - xs.mean(), lab.contact_y_px - ys.mean()) < 20.0
    # the CM's own tip is a CM pixel
    assert rod[int(round(lab.tip_y_px)), int(round(lab.tip_x_px))]


def test_a_finger_from_the_image_edge_is_an_obstacle(cfg: VisionConfig) -> None:
    # a hand: a wide capsule coming in from the right edge, touching the CM's side
    seg = Segmenter.from_config(cfg)
    grey = sy.draw(sy.Scene(), -0.2, np.random.default_rng(6))
    import cv2

    finger = np.zeros_like(grey)
    cv2.line(finger, (330, 150), (168, 150), 255, thickness=44)
    free = grey.copy()
    cv2.line(free, (330, 150), (200, 150), 60, thickness=44)  # 30+ px short of the CM
    touching = grey.copy()
    touching[finger > 0] = 60
    assert not seg.label(free).collision
    assert seg.label(touching).collision


def test_no_cm_at_the_base_is_invalid(cfg: VisionConfig) -> None:
    seg = Segmenter.from_config(cfg)
    blank = np.full((240, 320), 205, np.uint8)
    lab = seg.label(blank)
    assert not lab.valid and not lab.collision
    assert np.isnan(lab.cm_cx_px)


def test_bright_objects_on_dark_background_work_the_same(cfg: VisionConfig) -> None:
    scene = sy.Scene(obstacles=(RIGHT,))
    rng = np.random.default_rng(7)
    dark = Segmenter.from_config(cfg)
    bright = Segmenter.from_config(cfg.model_copy(update={"foreground": "bright", "threshold": 255 - cfg.threshold}))
    for bend in (0.0, 1.3):
        grey = sy.draw(scene, bend, rng)
        assert dark.label(grey).collision == bright.label(255 - grey).collision == (bend > 1)


def _gap_scene(gap_px: float, seed: int) -> np.ndarray:
    """A straight CM (18 px) beside a 36 px block, ``gap_px`` apart, drawn 8x
    finer and averaged down (a sub-pixel gap), blurred (sigma 1) and noisy (sigma 2)."""
    import cv2

    k = 8
    img = np.full((240 * k, 320 * k), 205.0, np.float32)
    img[210 * k :, 136 * k : 184 * k] = 45.0  # mount
    img[105 * k : 210 * k, 151 * k : 169 * k] = 55.0  # CM, x 151..169
    x0 = int(round((169 + gap_px) * k))
    img[110 * k : 170 * k, x0 : x0 + 36 * k] = 51.0  # ABS block to its right
    grey = cv2.resize(img, (320, 240), interpolation=cv2.INTER_AREA)
    grey = cv2.GaussianBlur(grey, (0, 0), 1.0) + np.random.default_rng(seed).normal(0, 2, grey.shape).astype(np.float32)
    return np.clip(grey, 0, 255).astype(np.uint8)


def _point_contact_scene(gap_px: float, seed: int) -> np.ndarray:
    """A straight CM beside a round ABS obstacle (27 px across) that meets its
    side at one point, ``gap_px`` apart (negative: overlapping), drawn 8x finer
    at true size, blurred (sigma 1), noisy (sigma 2) and JPEG-compressed (85),
    as the simulator's camera does."""
    import cv2

    k = 8
    img = np.full((240 * k, 320 * k), 205.0, np.float32)
    img[210 * k :, 136 * k : 184 * k] = 45.0  # mount
    img[105 * k : 210 * k, 151 * k : 169 * k] = 55.0  # CM: pixels 151..168, its edge at x = 168.5
    r = 13.5
    centre = np.array([168.5 + gap_px + r, 140.0]) * k + (k - 1) / 2  # pixel centres on the fine grid
    cv2.circle(img, tuple(int(v) for v in np.round(centre * 16)), int(round(r * k * 16)), 51.0, -1, cv2.LINE_8, 4)
    grey = cv2.resize(img, (320, 240), interpolation=cv2.INTER_AREA)
    grey = cv2.GaussianBlur(grey, (0, 0), 1.0) + np.random.default_rng(seed).normal(0, 2, grey.shape).astype(np.float32)
    ok, buf = cv2.imencode(".jpg", np.clip(grey, 0, 255).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 85])
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)


def test_a_sub_pixel_gap_is_clear_and_a_touch_is_a_collision(cfg: VisionConfig) -> None:
    # given a 0.7 px gap, which blur closes below any threshold
    seg = Segmenter.from_config(cfg)
    plain = Segmenter.from_config(cfg.model_copy(update={"gap_ridge_px": 0}))
    for seed in range(5):
        gap = _gap_scene(0.7, seed)
        # then the plain algorithm joins them, the ridge test does not
        assert plain.label(gap).collision
        assert not seg.label(gap).collision, seed
        # and touching is a collision either way
        assert seg.label(_gap_scene(0.0, seed)).collision
        assert seg.label(_gap_scene(-2.0, seed)).collision


def test_a_point_contact_stays_one_region(cfg: VisionConfig) -> None:
    """A stiff obstacle touches the CM at one point (the simulated ABS
    indents it by about 0.01 mm): the image keeps a faint bright saddle
    there, which the gap cut must not take for a gap."""
    seg = Segmenter.from_config(cfg)
    unsmoothed = Segmenter.from_config(cfg.model_copy(update={"gap_smooth_sigma_px": 0.0}))
    seeds = range(30)
    for seed in seeds:
        assert seg.label(_point_contact_scene(0.0, seed)).collision, seed
        assert seg.label(_point_contact_scene(-0.1, seed)).collision, seed
        assert not seg.label(_point_contact_scene(0.7, seed)).collision, seed
    # the smoothing is what keeps the saddle whole: on the unsmoothed image,
    # with the same ridge height, noise cuts some touching pairs apart
    touching = [unsmoothed.label(_point_contact_scene(g, s)).collision for s in seeds for g in (0.0, -0.1)]
    assert not all(touching)
