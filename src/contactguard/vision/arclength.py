"""Arc length along the segmented CM, from its base, of a point on it.

The contact point a frame shows (``FrameLabel.contact_x_px, contact_y_px``)
lies on the CM's outline; a surgeon (and the location model) needs where it
is along the body. The CM's own pixels are ordered by their geodesic
distance from the mount (inside the mask; a 3x3 chamfer, within 4 % of
Euclidean, computed by a numba function); the
centroid of each band of ``band_px`` pixels of that distance is a point of the
centreline (a rod's cross-section is symmetric about it), so the centreline
is the base point followed by those centroids. The contact point's arc length
is that of its nearest point on this polyline (its orthogonal projection),
extended past the last centroid along the last segment, and clipped to the
CM's length. Lengths are measured between centroids, in the image's own
Euclidean metric: the chamfer only orders the pixels.

Units: pixels; the label stage divides by ``vision.px_per_mm``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_MIN_BAND_PX = 4  # a band with fewer pixels (a sliver) gives no centreline point


@njit(cache=True)
def _chamfer(mask: np.ndarray, seed: np.ndarray) -> np.ndarray:  # pragma: no cover (numba)
    # forward and backward raster passes of the 3x3 chamfer (5 along an axis,
    # 7 diagonally: within 4 % of Euclidean), repeated until nothing changes
    # (a path that turns back needs another pair of passes)
    h, w = mask.shape
    big = np.int32(1 << 30)
    d = np.full((h, w), big, np.int32)
    for y in range(h):
        for x in range(w):
            if mask[y, x] and seed[y, x]:
                d[y, x] = 0
    changed = True
    while changed:
        changed = False
        for y in range(h):
            for x in range(w):
                if not mask[y, x]:
                    continue
                v = d[y, x]
                if x > 0 and d[y, x - 1] + 5 < v:
                    v = d[y, x - 1] + 5
                if y > 0:
                    if d[y - 1, x] + 5 < v:
                        v = d[y - 1, x] + 5
                    if x > 0 and d[y - 1, x - 1] + 7 < v:
                        v = d[y - 1, x - 1] + 7
                    if x < w - 1 and d[y - 1, x + 1] + 7 < v:
                        v = d[y - 1, x + 1] + 7
                if v < d[y, x]:
                    d[y, x] = v
                    changed = True
        for y in range(h - 1, -1, -1):
            for x in range(w - 1, -1, -1):
                if not mask[y, x]:
                    continue
                v = d[y, x]
                if x < w - 1 and d[y, x + 1] + 5 < v:
                    v = d[y, x + 1] + 5
                if y < h - 1:
                    if d[y + 1, x] + 5 < v:
                        v = d[y + 1, x] + 5
                    if x < w - 1 and d[y + 1, x + 1] + 7 < v:
                        v = d[y + 1, x + 1] + 7
                    if x > 0 and d[y + 1, x - 1] + 7 < v:
                        v = d[y + 1, x - 1] + 7
                if v < d[y, x]:
                    d[y, x] = v
                    changed = True
    return d


def geodesic_px(mask: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """Distance (px, float64; inf where not reached) from ``seed`` to each pixel
    of ``mask`` (both 0/1, HxW) along paths inside it (3x3 chamfer)."""
    d = _chamfer(np.ascontiguousarray(mask, np.uint8), np.ascontiguousarray(seed, np.uint8))
    out = d.astype(np.float64) / 5.0
    out[d >= (1 << 30)] = np.inf
    return out


def centreline_px(mask: np.ndarray, base_xy: tuple[float, float], band_px: int = 3) -> np.ndarray:
    """The CM's centreline (V, 2) in the mask's pixel coordinates, base first.

    ``mask``: the CM's own pixels (uint8 0/1) including the mount below the
    base; the wavefront starts from the mask's pixels at or below the base's
    row (the mount and the CM's root).
    """
    bx, by = base_xy
    h, w = mask.shape
    rows = np.arange(h)[:, None]
    seed = np.broadcast_to(rows >= int(math.floor(by)), (h, w)).astype(np.uint8)
    dist = geodesic_px(mask, seed)
    ys, xs = np.nonzero((dist > 0) & np.isfinite(dist))
    points = [np.array([bx, by], np.float64)]
    if xs.size:
        band = ((dist[ys, xs] - 1e-9) // band_px).astype(np.int64)
        n = np.bincount(band)
        sx = np.bincount(band, weights=xs)
        sy = np.bincount(band, weights=ys)
        ok = n >= _MIN_BAND_PX
        points += list(np.stack([sx[ok] / n[ok], sy[ok] / n[ok]], axis=1))
    return np.vstack(points)


def arc_length_px(line: np.ndarray, point: tuple[float, float], max_length_px: float = math.inf) -> float:
    """Arc length (px) along the polyline ``line`` (V, 2) of the nearest point to ``point``."""
    if len(line) < 2 or not all(math.isfinite(v) for v in point):
        return math.nan
    p = np.asarray(point, np.float64)
    a, b = line[:-1], line[1:]
    d = b - a
    seg = np.hypot(d[:, 0], d[:, 1])
    seg_sq = np.maximum(seg**2, 1e-12)
    t = np.einsum("ij,ij->i", p - a, d) / seg_sq
    t[:-1] = np.clip(t[:-1], 0.0, 1.0)
    t[-1] = max(t[-1], 0.0)  # beyond the last centroid: along the last segment
    near = a + t[:, None] * d
    i = int(np.argmin(np.hypot(near[:, 0] - p[0], near[:, 1] - p[1])))
    start = float(seg[:i].sum())
    return float(min(start + t[i] * seg[i], max_length_px))
