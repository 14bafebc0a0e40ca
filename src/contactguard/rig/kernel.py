"""The quasi-static solve of a whole session, compiled with numba.

The same mechanics as :class:`contactguard.rig.mechanics.Solver` (which is
the readable reference; a test holds the two to 1e-9 rad), written as loops
so that one frame costs microseconds instead of numpy's per-call overhead:
the default dataset is ~95,000 solves.

Obstacles are rows of ``shape_params`` (T, M, 8) per solve step and contact:
``[kind, p0..p6]`` with kind -1 absent, 0 capsule ``(ax, ay, bx, by, radius)``,
1 rounded box ``(cx, cy, half_x, half_y, cos, sin, radius)``; metres.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from contactguard.rig.geometry import Capsule, RoundedBox, Shape

ABSENT, CAPSULE, ROUNDED_BOX = -1.0, 0.0, 1.0


def shape_row(shape: Shape | None) -> np.ndarray:
    """The kernel's row (8,) for ``shape`` (None: absent)."""
    row = np.zeros(8)
    if shape is None:
        row[0] = ABSENT
    elif isinstance(shape, Capsule):
        row[:6] = (CAPSULE, shape.a[0], shape.a[1], shape.b[0], shape.b[1], shape.radius_m)
    elif isinstance(shape, RoundedBox):
        row[:] = (
            ROUNDED_BOX, shape.centre[0], shape.centre[1], shape.half_m[0], shape.half_m[1],
            np.cos(shape.angle_rad), np.sin(shape.angle_rad), shape.radius_m,
        )
    else:
        raise TypeError(f"no kernel form for {type(shape).__name__}")
    return row


def shape_from_row(row: np.ndarray) -> Shape:
    """The shape of a kernel row (the inverse of :func:`shape_row`)."""
    if row[0] == CAPSULE:
        return Capsule((float(row[1]), float(row[2])), (float(row[3]), float(row[4])), float(row[5]))
    if row[0] == ROUNDED_BOX:
        return RoundedBox(
            (float(row[1]), float(row[2])), (float(row[3]), float(row[4])),
            float(np.arctan2(row[6], row[5])), float(row[7]),
        )
    raise ValueError("an absent row has no shape")


@njit(cache=True)
def _sd(prm: np.ndarray, px: float, py: float) -> tuple[float, float, float]:
    """Signed distance (m) of (px, py) to the shape ``prm`` and its unit gradient."""
    if prm[0] == 0.0:
        ax, ay, bx, by, rho = prm[1], prm[2], prm[3], prm[4], prm[5]
        abx, aby = bx - ax, by - ay
        dx, dy = px - ax, py - ay
        den = abx * abx + aby * aby
        if den > 0.0:
            t = (dx * abx + dy * aby) / den
            t = min(max(t, 0.0), 1.0)
            dx -= t * abx
            dy -= t * aby
        dist = np.sqrt(dx * dx + dy * dy)
        if dist < 1e-15:
            return -rho, 1.0, 0.0
        return dist - rho, dx / dist, dy / dist
    cx, cy, hx, hy, c, s, rho = prm[1], prm[2], prm[3], prm[4], prm[5], prm[6], prm[7]
    rx, ry = px - cx, py - cy
    lx = rx * c + ry * s
    ly = -rx * s + ry * c
    sx = 1.0 if lx >= 0.0 else -1.0
    sy = 1.0 if ly >= 0.0 else -1.0
    qx = abs(lx) - (hx - rho)
    qy = abs(ly) - (hy - rho)
    ox, oy = max(qx, 0.0), max(qy, 0.0)
    ol = np.sqrt(ox * ox + oy * oy)
    sd = ol + min(max(qx, qy), 0.0) - rho
    if ol > 1e-15:
        nlx, nly = sx * ox / ol, sy * oy / ol
    elif qx >= qy:
        nlx, nly = sx, 0.0
    else:
        nlx, nly = 0.0, sy
    return sd, nlx * c - nly * s, nlx * s + nly * c


@njit(cache=True)
def _cable(stretch: float, k: float, t_max: float) -> tuple[float, float, float]:
    if stretch <= 0.0:
        return 0.0, 0.0, 0.0
    s_max = t_max / k
    if stretch <= s_max:
        return 0.5 * k * stretch * stretch, k * stretch, k
    return 0.5 * k * s_max * s_max + t_max * (stretch - s_max), t_max, 0.0


@njit(cache=True)
def _eval(q, q0, k, piece, base_angle, radius, lever, kc, tmax, w, u0, u1, shapes, kpen, xv,
          g, h, pts, pen, force, s_acc, s_pts, tension):
    """Energy (J); fills gradient ``g``, Hessian ``h``, contact points, and per
    contact the deepest indentation, total force and force x arc length."""
    n = q.shape[0]
    e = 0.0
    theta = 0.0
    for j in range(n):
        dq = q[j] - q0[j]
        g[j] = k[j] * dq
        e += 0.5 * k[j] * dq * dq
        theta += w[j] * q[j]
        for i in range(n):
            h[j, i] = 0.0
        h[j, j] = k[j]
    el, tl, kl = _cable(u0 - lever * theta, kc, tmax)
    er, tr, kr = _cable(u1 + lever * theta, kc, tmax)
    e += el + er
    tension[0] = tl
    tension[1] = tr
    kk = lever * lever * (kl + kr)
    for j in range(n):
        g[j] += lever * (tr - tl) * w[j]
        if kk != 0.0:
            for i in range(n):
                h[j, i] += kk * w[j] * w[i]
    # forward kinematics: point c is the end of piece c (pieces 0..n)
    phi = base_angle
    x = 0.0
    y = 0.0
    for c in range(n + 1):
        if c > 0:
            phi += q[c - 1]
        x += piece[c] * np.cos(phi)
        y += piece[c] * np.sin(phi)
        pts[c, 0] = x
        pts[c, 1] = y
    a = np.empty(n)
    for m in range(shapes.shape[0]):
        pen[m] = 0.0
        force[m] = 0.0
        s_acc[m] = 0.0
        if shapes[m, 0] < 0.0:
            continue
        k1, k2, set_m = kpen[m, 0], kpen[m, 1], xv[m]
        for c in range(n + 1):
            sdc, nx, ny = _sd(shapes[m], pts[c, 0], pts[c, 1])
            d = radius - sdc
            if d <= 0.0:
                continue
            f = k1 * d
            stiff = k1
            e += 0.5 * k1 * d * d
            dv = d - set_m
            if k2 != 0.0 and dv > 0.0:
                f += k2 * dv
                stiff += k2
                e += 0.5 * k2 * dv * dv
            if d > pen[m]:
                pen[m] = d
            force[m] += f
            s_acc[m] += f * s_pts[c]
            # d(indentation)/dq_j = -cross(p_c - p_j, n) for joints j < c
            for j in range(n):
                if j < c:
                    a[j] = (pts[c, 0] - pts[j, 0]) * ny - (pts[c, 1] - pts[j, 1]) * nx
                else:
                    a[j] = 0.0
            for j in range(c):
                g[j] -= f * a[j]
                for i in range(c):
                    h[j, i] += stiff * a[j] * a[i]
    return e


@njit(cache=True)
def _chol_solve(h, rhs, out):
    """Solve h x = rhs for symmetric positive definite ``h`` (overwritten by its factor)."""
    n = h.shape[0]
    for j in range(n):
        s = h[j, j]
        for p in range(j):
            s -= h[j, p] * h[j, p]
        d = np.sqrt(s)
        h[j, j] = d
        for i in range(j + 1, n):
            s = h[i, j]
            for p in range(j):
                s -= h[i, p] * h[j, p]
            h[i, j] = s / d
    for i in range(n):
        s = rhs[i]
        for p in range(i):
            s -= h[i, p] * out[p]
        out[i] = s / h[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for p in range(i + 1, n):
            s -= h[p, i] * out[p]
        out[i] = s / h[i, i]


@njit(cache=True)
def solve_sequence(k, q0, piece, base_angle, radius, lever, kc, tmax, mu, tol, max_iter,
                   times, strokes, shapes, kpen, relax_rate, q_init):
    """Equilibria of a sequence of frames, each warm-started from the last.

    ``times`` (T,) s, ``strokes`` (T, 2) m (left, right), ``shapes`` (T, M, 8),
    ``kpen`` (M, 2) N/m per contact point (elastic, viscous branch),
    ``relax_rate`` (M,) 1/s of the viscous set point, ``q_init`` (N,) rad.
    Returns q (T, N), points (T, N+1, 2), tensions (T, 2), and per contact
    penetration (T, M) m, force (T, M) N, force-weighted arc length (T, M) m
    (NaN without contact), Newton iterations (T,).
    """
    n_t = times.shape[0]
    n = q0.shape[0]
    n_c = shapes.shape[1]
    q_out = np.empty((n_t, n))
    p_out = np.empty((n_t, n + 1, 2))
    t_out = np.empty((n_t, 2))
    pen_out = np.zeros((n_t, n_c))
    f_out = np.zeros((n_t, n_c))
    s_out = np.full((n_t, n_c), np.nan)
    it_out = np.zeros(n_t, dtype=np.int64)
    s_pts = np.empty(n + 1)
    acc = 0.0
    for c in range(n + 1):
        acc += piece[c]
        s_pts[c] = acc
    kmin = k.min()
    g_tol = kmin * tol
    q = q_init.copy()
    qn = np.empty(n)
    w = np.empty(n)
    g = np.empty(n)
    h = np.empty((n, n))
    g2 = np.empty(n)
    h2 = np.empty((n, n))
    step = np.empty(n)
    rhs = np.empty(n)
    pts = np.empty((n + 1, 2))
    pts2 = np.empty((n + 1, 2))
    pen = np.zeros(n_c)
    force = np.zeros(n_c)
    s_acc = np.zeros(n_c)
    pen2 = np.zeros(n_c)
    force2 = np.zeros(n_c)
    s_acc2 = np.zeros(n_c)
    ten = np.zeros(2)
    ten2 = np.zeros(2)
    xv = np.zeros(n_c)
    t_prev = times[0] if n_t > 0 else 0.0
    for t in range(n_t):
        # capstan friction from the previous frame's wrap
        wrap = 0.0
        for j in range(n):
            w[j] = np.exp(-mu * wrap)
            wrap += abs(q[j])
        u0, u1 = strokes[t, 0], strokes[t, 1]
        sh = shapes[t]
        e = _eval(q, q0, k, piece, base_angle, radius, lever, kc, tmax, w, u0, u1, sh, kpen, xv,
                  g, h, pts, pen, force, s_acc, s_pts, ten)
        it = 0
        while it < max_iter:
            gn = 0.0
            for j in range(n):
                gn += g[j] * g[j]
            if np.sqrt(gn) < g_tol:
                break
            it += 1
            for j in range(n):
                rhs[j] = -g[j]
            _chol_solve(h, rhs, step)
            slope = 0.0
            for j in range(n):
                slope += g[j] * step[j]
            alpha = 1.0
            while True:
                for j in range(n):
                    qn[j] = q[j] + alpha * step[j]
                en = _eval(qn, q0, k, piece, base_angle, radius, lever, kc, tmax, w, u0, u1, sh, kpen, xv,
                           g2, h2, pts2, pen2, force2, s_acc2, s_pts, ten2)
                if en <= e + 1e-4 * alpha * slope or alpha < 1e-6:
                    break
                alpha *= 0.5
            big = 0.0
            for j in range(n):
                big = max(big, abs(alpha * step[j]))
                q[j] = qn[j]
            e = en
            g, g2 = g2, g
            h, h2 = h2, h
            pts, pts2 = pts2, pts
            pen, pen2 = pen2, pen
            force, force2 = force2, force
            s_acc, s_acc2 = s_acc2, s_acc
            ten, ten2 = ten2, ten
            if big < tol:
                break
        q_out[t] = q
        p_out[t] = pts
        t_out[t, 0] = ten[0]
        t_out[t, 1] = ten[1]
        it_out[t] = it
        dt = times[t] - t_prev
        t_prev = times[t]
        for m in range(n_c):
            pen_out[t, m] = pen[m]
            f_out[t, m] = force[m]
            if force[m] > 0.0:
                s_out[t, m] = s_acc[m] / force[m]
            # the viscous branch's set point follows the indentation
            xv[m] += (pen[m] - xv[m]) * (1.0 - np.exp(-dt * relax_rate[m]))
    return q_out, p_out, t_out, pen_out, f_out, s_out, it_out
