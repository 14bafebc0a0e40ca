"""Segmentation of one overhead frame and its collision label.

The paper's algorithm: grey image, threshold, an erosion then a dilation with
small kernels, connected components. The CM's component is the one anchored at
its base; any other large component is an obstacle; the frame is a collision
when the CM and an obstacle form one region.

"Form one region" is decided by shape, not by a remembered area: the CM is a
rod of known width, an obstacle (an oval, a block of gelatin or foam, a hand)
is wider. No disc wider than the rod fits anywhere in the CM alone, whatever
its bend; a disc of ``obstacle_min_width_px`` fits in any obstacle merged
with it. The distance transform of the CM's component says where such a disc
fits (its core). This needs no state across frames, no reference area and no clear
frame to learn from, so a moving hand or an obstacle that touches in the first
frame is labelled like any other. docs/labels.md explains the choice.

Units: pixels of the image as recorded; x to the right, y down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from contactguard.vision.arclength import arc_length_px, centreline_px
from contactguard.vision.config import VisionConfig


@dataclass(frozen=True, slots=True)
class FrameLabel:
    """What one frame shows. Coordinates in pixels; NaN where not defined."""

    valid: bool  # the CM was found
    collision: bool
    n_components: int  # large components: the CM (merged or not) and separate obstacles
    cm_area_px: int  # area of the CM's component (CM and any obstacle merged with it)
    cm_only_area_px: int  # the CM's own pixels (the obstacle part removed)
    cm_cx_px: float  # centroid of the CM's own pixels
    cm_cy_px: float
    tip_x_px: float  # the CM pixel farthest from the base
    tip_y_px: float
    contact_x_px: float  # centroid of the CM pixels touching the obstacle part
    contact_y_px: float
    # arc length (px) along the CM's centreline from its base to the contact point
    contact_s_px: float = math.nan


_K3 = np.ones((3, 3), np.uint8)
INVALID = FrameLabel(False, False, 0, 0, 0, *([math.nan] * 6))


@dataclass(frozen=True)
class Segmenter:
    """Kernels and fixed geometry prepared once from the config, for speed."""

    cfg: VisionConfig
    erode_kernel: np.ndarray
    dilate_kernel: np.ndarray
    band_kernel: np.ndarray
    core_radius_px: float
    ridge_kernel: np.ndarray
    # squared distance of every pixel from the base, per image shape (for the tip)
    _from_base: dict[tuple[int, int], np.ndarray] = field(default_factory=dict, compare=False, repr=False)

    @classmethod
    def from_config(cls, cfg: VisionConfig) -> Segmenter:
        return cls(
            cfg=cfg,
            erode_kernel=np.ones((cfg.erode_px, cfg.erode_px), np.uint8),
            dilate_kernel=np.ones((cfg.dilate_px, cfg.dilate_px), np.uint8),
            band_kernel=np.ones((2 * cfg.contact_band_px + 1,) * 2, np.uint8),
            core_radius_px=cfg.obstacle_min_width_px / 2.0,
            ridge_kernel=np.ones((max(cfg.gap_ridge_px, 1),) * 2, np.uint8),
        )

    def base_px(self, shape: tuple[int, ...]) -> tuple[int, int]:
        h, w = shape[:2]
        x, y = self.cfg.base_px
        return min(max(int(round(x)), 0), w - 1), min(max(int(round(y)), 0), h - 1)

    def from_base_sq(self, shape: tuple[int, ...]) -> np.ndarray:
        """Squared distance (px^2, float32, HxW) of each pixel from the base."""
        key = (int(shape[0]), int(shape[1]))
        d = self._from_base.get(key)
        if d is None:
            bx, by = self.base_px(key)
            yy, xx = np.mgrid[0 : key[0], 0 : key[1]].astype(np.float32)
            d = (xx - bx) ** 2 + (yy - by) ** 2
            self._from_base[key] = d
        return d

    def tip(self, mask: np.ndarray, x0: int, y0: int, shape: tuple[int, ...]) -> tuple[float, float]:
        """The pixel of ``mask`` (a window at x0, y0) farthest from the base."""
        h, w = mask.shape
        _, _, _, (tx, ty) = cv2.minMaxLoc(self.from_base_sq(shape)[y0 : y0 + h, x0 : x0 + w], mask)
        return float(tx + x0), float(ty + y0)

    def binary(self, grey: np.ndarray) -> np.ndarray:
        """Threshold, cut narrow bright gaps, erode, dilate: 255 where an object is."""
        cfg = self.cfg
        if cfg.foreground == "bright":  # the same logic on the negative
            grey = cv2.bitwise_not(grey)
            thr = 255 - cfg.threshold
        else:
            thr = cfg.threshold
        _, mask = cv2.threshold(grey, thr, 255, cv2.THRESH_BINARY_INV)
        if cfg.gap_ridge_px:
            # Blur darkens a gap of a pixel or two between the CM and an
            # obstacle below the threshold, joining them before they touch. The
            # gap is still a bright ridge between two dark sides: the white
            # top-hat finds it; it is cut out (widened by a pixel so that no
            # diagonal step crosses it).
            # (on a lightly smoothed copy: the noise falls faster than the ridge)
            sigma = cfg.gap_smooth_sigma_px
            smooth = cv2.GaussianBlur(grey, (0, 0), sigma) if sigma > 0 else grey
            ridge = cv2.morphologyEx(smooth, cv2.MORPH_TOPHAT, self.ridge_kernel)
            cut = (ridge > cfg.gap_ridge_grey) & (smooth > cfg.gap_ridge_min_grey)
            mask[cv2.dilate(cut.view(np.uint8), _K3) > 0] = 0
        mask = cv2.erode(mask, self.erode_kernel)
        return cv2.dilate(mask, self.dilate_kernel)

    def components(self, grey: np.ndarray) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        """``(n, labels, stats, centroids)`` of cv2.connectedComponentsWithStats on the binary image."""
        # BBDT (Grana) is about 2.5x faster here than OpenCV's default choice
        return cv2.connectedComponentsWithStatsWithAlgorithm(
            self.binary(grey), self.cfg.connectivity, cv2.CV_32S, cv2.CCL_GRANA
        )

    def cm_label(self, labels: np.ndarray, stats: np.ndarray) -> int:
        """Label of the CM's component (0 when none is at the base)."""
        bx, by = self.base_px(labels.shape)
        lab = int(labels[by, bx])
        if lab:
            return lab
        r = self.cfg.base_search_px
        if r == 0:
            return 0
        h, w = labels.shape
        window = labels[max(by - r, 0) : min(by + r + 1, h), max(bx - r, 0) : min(bx + r + 1, w)]
        near = np.unique(window)
        near = near[near > 0]
        if near.size == 0:
            return 0
        return int(near[np.argmax(stats[near, cv2.CC_STAT_AREA])])

    def label(self, grey: np.ndarray) -> FrameLabel:
        """Segment one grey frame (uint8, HxW) and decide whether it shows a collision."""
        cfg = self.cfg
        _, labels, stats, centroids = self.components(grey)
        areas = stats[:, cv2.CC_STAT_AREA]
        n_large = int(np.count_nonzero(areas[1:] >= cfg.min_obstacle_area_px))
        cm = self.cm_label(labels, stats)
        if cm == 0 or areas[cm] < cfg.min_cm_area_px:
            return FrameLabel(False, False, n_large, int(areas[cm]) if cm else 0, 0, *([math.nan] * 6))
        x0, y0, bw, bh = (int(v) for v in stats[cm, :4])
        mask = (labels[y0 : y0 + bh, x0 : x0 + bw] == cm).view(np.uint8)
        bx, by = self.base_px(labels.shape)
        # distance of each pixel of the region to its outline: the radius of the
        # largest disc centred there that fits in the region (the pad makes the
        # window's edge an outline too)
        padded = cv2.copyMakeBorder(mask, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
        # holes (noise the gap cut took out of an obstacle) must not shrink its
        # discs: fill what the outside cannot reach
        outside = padded.copy()
        cv2.floodFill(outside, None, (0, 0), 1)
        padded[outside == 0] = 1
        # (the 5x5 chamfer is within 2 % of exact and four times faster)
        inside = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_5)[1:-1, 1:-1]
        core = (inside > self.core_radius_px).view(np.uint8)
        if cfg.base_exclusion_px:
            cv2.circle(core, (bx - x0, by - y0), cfg.base_exclusion_px, 0, thickness=-1)
        if cv2.countNonZero(core) < cfg.min_core_area_px:
            tx, ty = self.tip(mask, x0, y0, labels.shape)
            cx, cy = centroids[cm]
            return FrameLabel(
                True, False, n_large, int(areas[cm]), int(areas[cm]), float(cx), float(cy), tx, ty, math.nan, math.nan
            )
        # Collision: the obstacle part is every disc of that radius that fits
        # (the opening of the region), the rest is the CM.
        to_core = cv2.distanceTransform(1 - core, cv2.DIST_L2, cv2.DIST_MASK_5)
        obstacle = ((to_core <= self.core_radius_px).view(np.uint8)) & mask
        cm_part = mask & (1 - obstacle)
        # the CM is the piece attached to the base and any piece of rod beyond
        # the obstacle; the opening's slivers (trimmed corners) are not
        n, parts, pstats, _ = cv2.connectedComponentsWithStats(cm_part, connectivity=8, ltype=cv2.CV_32S)
        if n > 2:
            keep = pstats[:, cv2.CC_STAT_AREA] >= self.core_radius_px**2
            keep[0] = False
            keep[_nearest_part(parts, pstats, bx - x0, by - y0)] = True
            cm_part = keep[parts].view(np.uint8)
        ys, xs = np.nonzero(cm_part)
        band = cm_part & cv2.dilate(obstacle, self.band_kernel)
        bys, bxs = np.nonzero(band)
        if xs.size == 0:  # the whole component looked like an obstacle
            ys, xs = np.nonzero(mask)
        if bxs.size == 0:
            bys, bxs = np.nonzero(obstacle)
        tx, ty = self.tip(cm_part if cm_part.any() else mask, x0, y0, labels.shape)
        contact = (float(bxs.mean()), float(bys.mean()))
        line = centreline_px(cm_part if cm_part.any() else mask, (bx - x0, by - y0), cfg.centreline_band_px)
        s_px = arc_length_px(line, contact, cfg.cm_length_mm * cfg.px_per_mm if cfg.cm_length_mm else math.inf)
        return FrameLabel(
            True, True, n_large, int(areas[cm]), int(xs.size), float(xs.mean() + x0), float(ys.mean() + y0),
            tx, ty, contact[0] + x0, contact[1] + y0, s_px,
        )


def _nearest_part(parts: np.ndarray, pstats: np.ndarray, bx: int, by: int) -> int:
    """The part containing (or nearest to) the base; the largest one breaks ties."""
    h, w = parts.shape
    if 0 <= by < h and 0 <= bx < w and parts[by, bx]:
        return int(parts[by, bx])
    ys, xs = np.nonzero(parts)
    d = (xs - bx) ** 2 + (ys - by) ** 2
    nearest = parts[ys[d <= d.min() + 4], xs[d <= d.min() + 4]]
    cand = np.unique(nearest)
    return int(cand[np.argmax(pstats[cand, cv2.CC_STAT_AREA])])


def decode_grey(data: bytes) -> np.ndarray | None:
    """Decode PNG/JPEG bytes to a uint8 grey image; None when the bytes are not an image."""
    buf = np.frombuffer(data, np.uint8)
    if buf.size == 0:
        return None
    return cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE)
