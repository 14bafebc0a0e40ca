"""The contact point's arc length along the segmented CM (vision.arclength)."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from contactguard.config import load_params
from contactguard.rig.camera import Camera
from contactguard.rig.geometry import Capsule
from contactguard.vision.arclength import arc_length_px, centreline_px
from contactguard.vision.segment import Segmenter

ROOT = Path(__file__).resolve().parents[2]


def _arc_centreline(length_m: float, curvature: float, n: int = 200) -> np.ndarray:
    """A constant-curvature CM from the origin, pointing up (+y), bending to +x."""
    s = np.linspace(0.0, length_m, n)
    if abs(curvature) < 1e-9:
        return np.stack([np.zeros_like(s), s], axis=1)
    return np.stack([(1 - np.cos(curvature * s)) / curvature, np.sin(curvature * s) / curvature], axis=1)


def _touch_frame(params, curvature: float, side: int, s_mm: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The simulator's camera frame of a bent CM and a round obstacle pressing
    0.2 mm into its side (``side`` +1 left of the tangent, -1 right) at ``s_mm``."""
    radius_m = 3e-3
    cam = Camera(params.sim.camera, radius_m, np.random.default_rng(0))
    line = _arc_centreline(35e-3, curvature)
    i = int(np.argmin(np.abs(np.linspace(0, 35, len(line)) - s_mm)))
    tang = line[min(i + 1, len(line) - 1)] - line[max(i - 1, 0)]
    tang /= np.hypot(*tang)
    normal = side * np.array([-tang[1], tang[0]])
    ob_r = 6e-3
    centre = line[i] + normal * (radius_m + ob_r - 0.2e-3)
    obstacle = Capsule(tuple(centre), tuple(centre + 1e-6), ob_r)
    return cam.expose(cam.albedo(line, [(obstacle, 0.3)]), np.random.default_rng(1))


def test_contact_arc_length_from_rendered_frames_is_within_a_pixel_in_the_median() -> None:
    params = load_params(ROOT / "params.yaml")
    seg = Segmenter.from_config(params.vision)
    errors = []
    for curvature in (0.0, 25.0, -40.0):
        for side in (1, -1):
            for s_mm in (12.0, 22.0, 30.0):
                label = seg.label(_touch_frame(params, curvature, side, s_mm))
                assert label.collision
                errors.append(label.contact_s_px / params.vision.px_per_mm - s_mm)
    err = np.abs(errors)
    pixel_mm = 1.0 / params.vision.px_per_mm
    assert np.median(err) <= pixel_mm  # a pixel (0.33 mm) in the median
    assert err.max() <= 2.0  # and the goal's p90 (2 mm) for every one


def test_arc_length_follows_a_bent_polyline_and_clips_to_the_length() -> None:
    mask = np.zeros((200, 200), np.uint8)
    # an L-shaped rod 9 px wide: up 100 px from the base (100, 190), then right 60 px
    cv2.rectangle(mask, (96, 90), (104, 199), 1, -1)
    cv2.rectangle(mask, (96, 90), (164, 98), 1, -1)
    line = centreline_px(mask, (100.0, 190.0), 3)
    # a point on the rod's lower edge 30 px along the second leg: arc ~ 96 + 30
    s = arc_length_px(line, (130.0, 99.0))
    assert abs(s - (190 - 94 + 30)) < 4.0  # the corner rounds the centreline by a few px
    assert arc_length_px(line, (100.0, 150.0)) == pytest.approx(40.0, abs=1.5)
    assert arc_length_px(line, (170.0, 94.0), max_length_px=120.0) == 120.0
    assert math.isnan(arc_length_px(line, (math.nan, 1.0)))
