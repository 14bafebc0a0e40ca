"""Obstacle shapes with exact signed distances and exact gradients.

Newton's method on the contact penalty needs the distance and its gradient to
agree exactly: an approximate normal (e.g. a sampled ellipse) makes the
solver stall. Both shapes here have closed forms: a capsule (a segment grown
by a radius: a stadium-shaped oval, a circle when the segment is a point, a
finger) and a rounded box (a rectangle grown by a radius: a block of foam or
gelatin). World coordinates are metres, the CM's base at the origin, the
straight CM along +y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_EPS = 1e-15


@dataclass(frozen=True)
class Capsule:
    """Points within ``radius_m`` of the segment ``a``-``b`` (metres)."""

    a: tuple[float, float]
    b: tuple[float, float]
    radius_m: float

    def signed_distance(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (m, shape (M,)) of points ``p`` (M, 2) and its unit gradient (M, 2)."""
        ax, ay = self.a
        abx, aby = self.b[0] - ax, self.b[1] - ay
        apx = p[:, 0] - ax
        apy = p[:, 1] - ay
        den = abx * abx + aby * aby
        if den > 0:
            t = (apx * abx + apy * aby) / den
            np.clip(t, 0.0, 1.0, out=t)
            apx -= t * abx
            apy -= t * aby
        dist = np.hypot(apx, apy)
        # On the axis itself (never reached by a contact: that is radius_m deep)
        # any unit normal is a valid subgradient.
        on_axis = dist < _EPS
        safe = np.where(on_axis, 1.0, dist)
        n = np.empty_like(p)
        n[:, 0] = np.where(on_axis, 1.0, apx / safe)
        n[:, 1] = np.where(on_axis, 0.0, apy / safe)
        return dist - self.radius_m, n

    def to_dict(self) -> dict[str, object]:
        return {"kind": "capsule", "a_m": list(self.a), "b_m": list(self.b), "radius_m": self.radius_m}


@dataclass(frozen=True)
class RoundedBox:
    """A rectangle of half extents ``half_m`` (before rounding) turned by
    ``angle_rad`` about ``centre``, its corners rounded by ``radius_m``
    (the outline stays within the half extents)."""

    centre: tuple[float, float]
    half_m: tuple[float, float]
    angle_rad: float
    radius_m: float

    def signed_distance(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance (m, shape (M,)) of points ``p`` (M, 2) and its unit gradient (M, 2)."""
        c, s = np.cos(self.angle_rad), np.sin(self.angle_rad)
        rel = p - np.asarray(self.centre)
        local = np.stack([rel[:, 0] * c + rel[:, 1] * s, -rel[:, 0] * s + rel[:, 1] * c], axis=1)
        sign = np.where(local >= 0, 1.0, -1.0)
        core = np.asarray(self.half_m) - self.radius_m
        qv = np.abs(local) - core
        outside = np.maximum(qv, 0.0)
        out_len = np.sqrt(np.einsum("ij,ij->i", outside, outside))
        inside = np.minimum(np.max(qv, axis=1), 0.0)
        sd = out_len + inside - self.radius_m
        n_local = np.where(
            (out_len > _EPS)[:, None],
            outside / np.maximum(out_len, _EPS)[:, None],
            np.eye(2)[np.argmax(qv, axis=1)],
        ) * sign
        n = np.stack([n_local[:, 0] * c - n_local[:, 1] * s, n_local[:, 0] * s + n_local[:, 1] * c], axis=1)
        return sd, n

    def corners(self) -> np.ndarray:
        """The four corners of the unrounded rectangle, (4, 2) metres."""
        hx, hy = self.half_m
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = np.cos(self.angle_rad), np.sin(self.angle_rad)
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.asarray(self.centre)

    def to_dict(self) -> dict[str, object]:
        return {
            "kind": "rounded_box",
            "centre_m": list(self.centre),
            "half_m": list(self.half_m),
            "angle_rad": self.angle_rad,
            "radius_m": self.radius_m,
        }


Shape = Capsule | RoundedBox


def translated(shape: Shape, dx: float, dy: float) -> Shape:
    """``shape`` moved by (dx, dy) metres."""
    if isinstance(shape, Capsule):
        return Capsule((shape.a[0] + dx, shape.a[1] + dy), (shape.b[0] + dx, shape.b[1] + dy), shape.radius_m)
    return RoundedBox((shape.centre[0] + dx, shape.centre[1] + dy), shape.half_m, shape.angle_rad, shape.radius_m)


def rod_surface_gap(vertices: np.ndarray, rod_radius_m: float, shape: Shape, samples_per_piece: int = 8) -> float:
    """Smallest distance (m) from the rod, the tube of ``rod_radius_m`` around
    the polyline ``vertices`` (V, 2), to ``shape``; negative where it
    penetrates. Checked on ``samples_per_piece`` points of every piece (finer
    than the solver's contact points, so it measures the solver)."""
    t = np.linspace(0.0, 1.0, samples_per_piece, endpoint=False)
    a, b = vertices[:-1], vertices[1:]
    pts = (a[:, None, :] + t[None, :, None] * (b - a)[:, None, :]).reshape(-1, 2)
    pts = np.vstack([pts, vertices[-1:]])
    sd, _ = shape.signed_distance(pts)
    return float(sd.min() - rod_radius_m)


def rod_penetration(vertices: np.ndarray, rod_radius_m: float, shape: Shape, samples_per_piece: int = 8) -> float:
    """Deepest penetration (m, >= 0) of the rod into ``shape`` (:func:`rod_surface_gap`)."""
    return max(0.0, -rod_surface_gap(vertices, rod_radius_m, shape, samples_per_piece))
