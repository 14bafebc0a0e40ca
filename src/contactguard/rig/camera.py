"""The overhead camera: a grey top view of the bending plane rendered from the
solved shape.

The image is reflectance times illumination: a white background under
uneven light (vignetting and a linear gradient), the dark mount at the
bottom centre, obstacles and a hand as filled shapes of their material's
albedo, the CM as its true-width outline (6 mm) with a metallic highlight
along its axis. Then optical blur, per-frame gain jitter, sensor noise, and
JPEG or PNG compression. docs/rig.md lists the pixel geometry and grey levels.

Every shape is drawn at its true size: rendered at ``SUPERSAMPLE`` times the
resolution without anti-aliasing, then box-averaged down, so an edge pixel's
grey is the covered fraction (edges within about 0.1 px). OpenCV's
anti-aliased fill (``LINE_AA``) is not used: it paints a coverage ramp
outside the polygon and so grows every shape by about 0.66 px, which closes
a gap between the CM and an obstacle 1.3 px (0.44 mm) too early.
"""

from __future__ import annotations

import cv2
import numpy as np

from contactguard.rig.config import CameraConfig
from contactguard.rig.geometry import Capsule, RoundedBox, Shape

SUPERSAMPLE = 4  # samples per pixel along each axis
_SHIFT = 4  # cv2 fixed-point sub-pixel bits: vertices at 1/16 of a fine pixel
_ONE = 1 << _SHIFT
_SAGITTA_PX = 0.02  # outlines follow arcs to within this
# cv2's fill (LINE_8) also covers every fine pixel its outline passes through:
# measured, a shape grows by half a fine pixel all round, so outlines are
# drawn that much inside
_INSET_PX = 0.5 / SUPERSAMPLE
_NOISE_FIELDS = 4
_NOISE_PAD = 48


class Camera:
    """Renders one session's frames (its lighting is drawn from ``rng``)."""

    def __init__(self, cfg: CameraConfig, rod_radius_m: float, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rod_radius_m = rod_radius_m
        w, h = cfg.width_px, cfg.height_px
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r2 = ((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
        gradient = cfg.gradient_grey * rng.uniform(-1.0, 1.0) * (xx - w / 2) / (w / 2)
        illum = cfg.illumination * (1.0 - cfg.vignetting * r2) + gradient
        # albedo images hold reflectance x 255; this turns them into grey levels
        self._illum = (illum / 255.0).astype(np.float32)
        self._background = np.full((h * SUPERSAMPLE, w * SUPERSAMPLE), 255, np.uint8)
        bx, by = cfg.base_px
        half = cfg.mount_width_mm * 0.5 * cfg.px_per_mm - _INSET_PX
        top = by + _INSET_PX
        mount = np.array([[bx - half, top], [bx + half, top], [bx + half, h + 2], [bx - half, h + 2]])
        cv2.fillConvexPoly(self._background, self._fixed(mount), _grey(cfg.mount_albedo), cv2.LINE_8, _SHIFT)
        bank = (_NOISE_FIELDS, h + _NOISE_PAD, w + _NOISE_PAD)
        self._noise = (cfg.noise_grey * rng.standard_normal(bank)).astype(np.float32)
        sigma = cfg.blur_sigma_px
        # the kernel reaches 2 sigma (95 % of the spread, renormalised)
        self._ksize = (0, 0) if sigma <= 0 else (2 * int(np.ceil(2.0 * sigma)) + 1,) * 2
        self._outlines: dict[Shape, np.ndarray] = {}

    def to_px(self, xy_m: np.ndarray) -> np.ndarray:
        """Pixel coordinates (x right, y down) of world points ``xy_m`` (M, 2) metres."""
        c = self.cfg
        k = c.px_per_mm * 1e3
        return np.stack([c.base_px[0] + xy_m[:, 0] * k, c.base_px[1] - xy_m[:, 1] * k], axis=1)

    def _fixed(self, px: np.ndarray) -> np.ndarray:
        """Fixed-point coordinates on the fine grid of pixel coordinates ``px``
        (a pixel's centre is its integer coordinate on either grid)."""
        return np.round((px * SUPERSAMPLE + 0.5 * (SUPERSAMPLE - 1)) * _ONE).astype(np.int32)

    def mount_outline_m(self) -> np.ndarray:
        """The mount's corners in world metres (4, 2), down to the image's bottom edge."""
        c = self.cfg
        k = c.px_per_mm * 1e3
        depth = (c.height_px - c.base_px[1]) / k
        half = c.mount_width_mm * 0.5e-3
        return np.array([[-half, 0.0], [half, 0.0], [half, -depth], [-half, -depth]])

    def albedo(self, centreline_m: np.ndarray, shapes: list[tuple[Shape, float]]) -> np.ndarray:
        """Reflectance image (uint8, reflectance x 255, (H, W)) of the CM with
        centreline ``centreline_m`` (V, 2) (base first) and ``shapes`` (shape,
        albedo); an edge pixel holds the area-weighted mean of what covers it."""
        img = self._background.copy()
        k = self.cfg.px_per_mm * 1e3
        for shape, albedo in shapes:
            # a static obstacle's outline is the same in every frame
            if shape not in self._outlines:
                if len(self._outlines) > 64:
                    self._outlines.clear()
                self._outlines[shape] = self._fixed(self._outline_px(shape, k))
            cv2.fillPoly(img, [self._outlines[shape]], _grey(albedo), cv2.LINE_8, _SHIFT)
        px = self.to_px(centreline_m)
        outline = _tube_outline(px, max(self.rod_radius_m * k - _INSET_PX, 0.0))
        cv2.fillPoly(img, [self._fixed(outline)], _grey(self.cfg.cm_albedo), cv2.LINE_8, _SHIFT)
        stripe = max(1, int(round(0.5 * self.rod_radius_m * k)))
        cv2.polylines(
            img, [self._fixed(px[1:-1])], False, _grey(self.cfg.cm_highlight_albedo), stripe * SUPERSAMPLE,
            cv2.LINE_8, _SHIFT,
        )
        return cv2.resize(img, (self.cfg.width_px, self.cfg.height_px), interpolation=cv2.INTER_AREA)

    def _outline_px(self, shape: Shape, k: float) -> np.ndarray:
        if isinstance(shape, Capsule):
            a, b = self.to_px(np.array([shape.a, shape.b]))
            return _capsule_outline(a, b, max(shape.radius_m * k - _INSET_PX, 0.0))
        assert isinstance(shape, RoundedBox)
        return _rounded_box_outline(shape, self)

    def expose(self, albedo: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The camera's grey image (uint8 (H, W)) of a reflectance image: blur, light, gain, noise."""
        c = self.cfg
        # the lens blurs the scene; the light varies slowly, so blurring the
        # reflectance before lighting it is the same to well under a grey level
        img = cv2.GaussianBlur(albedo, self._ksize, c.blur_sigma_px) if self._ksize[0] else albedo
        gain = 1.0 + c.gain_jitter * float(rng.standard_normal())
        img = cv2.multiply(img, self._illum, dtype=cv2.CV_32F, scale=gain)
        if c.noise_grey > 0:
            # white Gaussian noise, cut at a random offset from a bank of fields
            # drawn once per session (drawing 77k normals per frame would cost
            # more than the rest of the frame)
            b = int(rng.integers(len(self._noise)))
            dy, dx = (int(v) for v in rng.integers(0, _NOISE_PAD + 1, size=2))
            img = cv2.add(img, self._noise[b, dy : dy + c.height_px, dx : dx + c.width_px])
        # grey levels stay far above 0 (albedo >= 0.2 under >= 150 of light), so
        # convertScaleAbs is a rounding, saturating cast
        return cv2.convertScaleAbs(img)

    def encode(self, img: np.ndarray) -> bytes:
        """The compressed image (JPEG or PNG, as configured)."""
        if self.cfg.encoding == "jpeg":
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, self.cfg.jpeg_quality])
        else:
            ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 3])
        if not ok:
            raise RuntimeError("cv2.imencode failed on a rendered frame")
        return buf.tobytes()


def _grey(albedo: float) -> int:
    return int(round(255 * albedo))


def _arc(centre: np.ndarray, radius: float, start: float, stop: float, n: int, px_per_unit: float = 1.0) -> np.ndarray:
    """At least ``n`` points on an arc, more where the chords would leave it
    by over ``_SAGITTA_PX`` (``px_per_unit``: pixels per unit of ``radius``)."""
    r_px = radius * px_per_unit
    if r_px > _SAGITTA_PX:
        step = 2.0 * np.arccos(1.0 - _SAGITTA_PX / r_px)
        n = max(n, int(np.ceil(abs(stop - start) / step)) + 1)
    t = np.linspace(start, stop, n)
    return centre + radius * np.stack([np.cos(t), np.sin(t)], axis=1)


def _capsule_outline(a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    d = b - a
    ang = np.arctan2(d[1], d[0]) if np.hypot(*d) > 0 else 0.0
    return np.vstack(
        [
            _arc(b, radius, ang - np.pi / 2, ang + np.pi / 2, 17),
            _arc(a, radius, ang + np.pi / 2, ang + 3 * np.pi / 2, 17),
        ]
    )


def _rounded_box_outline(box: RoundedBox, cam: Camera) -> np.ndarray:
    k = cam.cfg.px_per_mm * 1e3
    inset = _INSET_PX / k
    hx, hy = box.half_m[0] - inset, box.half_m[1] - inset
    r = max(box.radius_m - inset, 0.0)
    cx, cy = hx - r, hy - r
    local = np.vstack(
        [
            _arc(np.array([cx, cy]), r, 0.0, np.pi / 2, 6, k),
            _arc(np.array([-cx, cy]), r, np.pi / 2, np.pi, 6, k),
            _arc(np.array([-cx, -cy]), r, np.pi, 1.5 * np.pi, 6, k),
            _arc(np.array([cx, -cy]), r, 1.5 * np.pi, 2 * np.pi, 6, k),
        ]
    )
    c, s = np.cos(box.angle_rad), np.sin(box.angle_rad)
    world = local @ np.array([[c, s], [-s, c]]) + np.asarray(box.centre)
    return cam.to_px(world)


def _tube_outline(px: np.ndarray, radius: float) -> np.ndarray:
    """Outline (pixels) of a tube of ``radius`` px around the polyline ``px``
    (V, 2), flat at the base (it continues into the mount), round at the tip."""
    seg = np.diff(px, axis=0)
    seg /= np.maximum(np.hypot(seg[:, 0], seg[:, 1]), 1e-12)[:, None]
    tang = np.vstack([seg[:1], seg[:-1] + seg[1:], seg[-1:]])
    tang /= np.maximum(np.hypot(tang[:, 0], tang[:, 1]), 1e-12)[:, None]
    normal = np.stack([-tang[:, 1], tang[:, 0]], axis=1)
    left = px + radius * normal
    right = px - radius * normal
    # the base pieces reach 1 px into the mount so no seam shows
    left[0] -= tang[0]
    right[0] -= tang[0]
    ang = np.arctan2(tang[-1, 1], tang[-1, 0])
    tip = _arc(px[-1], radius, ang + np.pi / 2, ang - np.pi / 2, 15)
    return np.vstack([left, tip, right[::-1]])
