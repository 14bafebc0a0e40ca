"""Quasi-static mechanics of the cable-driven planar CM with penalty contact.

The rod is a chain of ``N`` rotational joints with relative angles ``q``
(rad, shape (N,)). Joint ``j`` sits at arc length ``(j + 1/2) h`` with
``h = L / N``; the pieces between joints are straight, the first and last
half a piece long, so the chain's tangent at each piece's midpoint is the
tangent of the continuous rod there (midpoint rule: the shape of a uniform
bend lies on the analytic arc to O(h^2)). The first piece is clamped in the
base, pointing along +y.

Energy (J) minimised per frame:

* bending ``sum 1/2 k_j (q_j - q0_j)^2`` with ``k_j = EI_j / h``;
* each cable a stiff spring on its stretch ``u -/+ r * sum w_j q_j`` (``u``
  the motor's cable stroke, ``r`` the lever arm); a cable cannot push (no
  energy when slack) and its motor stalls at ``max_tension_n`` (energy
  linear beyond). ``w_j = exp(-mu * wrap before j)`` is capstan friction,
  its wrap angle taken from the previous frame (the approximation keeps
  each frame's problem conservative);
* penalty contact at the ``N + 1`` piece ends (the rod as a chain of discs
  of the tube's radius) against each obstacle, with the material's
  stiffness and, for foam, a viscous branch whose set point lags the
  indentation.

Solved by Gauss-Newton in ``q`` (exact Hessian of bending and cables, the
Gauss-Newton part of the contact Hessian), warm-started from the previous
frame, with an Armijo backtracking line search on the energy.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from contactguard.rig.config import SimConfig
from contactguard.rig.geometry import Shape


@dataclass(frozen=True)
class Rod:
    """The rig's CM: per-joint constants (fixed for one rig, all SI)."""

    stiffness_n_m_per_rad: np.ndarray  # (N,) k_j
    rest_angle_rad: np.ndarray  # (N,) q0_j
    piece_length_m: np.ndarray  # (N+1,)
    radius_m: float
    lever_arm_m: float
    cable_stiffness_n_per_m: float
    pretension_n: float
    max_tension_n: float
    capstan_mu: float
    base_angle_rad: float = np.pi / 2

    @property
    def n_joints(self) -> int:
        return len(self.stiffness_n_m_per_rad)

    @property
    def length_m(self) -> float:
        return float(self.piece_length_m.sum())

    @property
    def joint_s_m(self) -> np.ndarray:
        """Arc length of each joint from the base, (N,) m."""
        return np.cumsum(self.piece_length_m)[:-1]

    @property
    def point_s_m(self) -> np.ndarray:
        """Arc length of each contact point (the N joints, then the tip), (N+1,) m."""
        return np.cumsum(self.piece_length_m)

    def strokes_m(self, bend_cmd_rad: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Cable strokes (left, right), m, that command a bend of ``bend_cmd_rad``
        with both cables at their pretension (left pulls toward +angle)."""
        base = self.pretension_n / self.cable_stiffness_n_per_m
        b = np.asarray(bend_cmd_rad, dtype=float)
        return base + self.lever_arm_m * b, base - self.lever_arm_m * b


def build_rod(cfg: SimConfig, rng: np.random.Generator) -> Rod:
    """The rig's rod from config; ``rng`` draws its per-joint spread (a property of the rig)."""
    n = cfg.rod.n_joints
    length = cfg.rod.length_mm * 1e-3
    h = length / n
    s = (np.arange(n) + 0.5) * h
    ei = cfg.rod.ei_n_m2 * (1.0 + cfg.rod.distal_stiffening * s / length)
    ei = ei * np.clip(1.0 + cfg.rod.stiffness_spread * rng.standard_normal(n), 0.5, 1.5)
    q0 = np.deg2rad(cfg.rod.rest_angle_spread_deg) * rng.standard_normal(n)
    pieces = np.full(n + 1, h)
    pieces[0] = pieces[-1] = h / 2
    return Rod(
        stiffness_n_m_per_rad=ei / h,
        rest_angle_rad=q0,
        piece_length_m=pieces,
        radius_m=cfg.rod.outer_diameter_mm * 0.5e-3,
        lever_arm_m=cfg.cables.lever_arm_mm * 1e-3,
        cable_stiffness_n_per_m=cfg.cables.stiffness_n_per_m,
        pretension_n=cfg.cables.pretension_n,
        max_tension_n=cfg.cables.max_tension_n,
        capstan_mu=cfg.cables.capstan_mu,
    )


def contact_scale(rod: Rod) -> float:
    """Per-point factor of a material's contact stiffness, which is per
    millimetre of rod in contact (a contact point stands for one piece), so
    the penalty does not change with the number of joints."""
    return float(rod.piece_length_m[1]) / 1e-3


def points(rod: Rod, q: np.ndarray) -> np.ndarray:
    """Contact points (the N joints, then the tip) of the shape ``q``, (N+1, 2) m."""
    phi = np.empty(len(q) + 1)
    phi[0] = 0.0
    np.cumsum(q, out=phi[1:])
    phi += rod.base_angle_rad
    steps = np.empty((len(phi), 2))
    np.cos(phi, out=steps[:, 0])
    np.sin(phi, out=steps[:, 1])
    steps *= rod.piece_length_m[:, None]
    return np.cumsum(steps, axis=0, out=steps)


def vertices(rod: Rod, q: np.ndarray) -> np.ndarray:
    """The polyline of the centreline: the base (origin), the joints, the tip, (N+2, 2) m."""
    return np.vstack([np.zeros((1, 2)), points(rod, q)])


def points_batch(rod: Rod, q: np.ndarray) -> np.ndarray:
    """:func:`points` for many shapes ``q`` (T, N) at once, (T, N+1, 2) m."""
    t = q.shape[0]
    phi = rod.base_angle_rad + np.concatenate([np.zeros((t, 1)), np.cumsum(q, axis=1)], axis=1)
    steps = rod.piece_length_m[None, :, None] * np.stack([np.cos(phi), np.sin(phi)], axis=2)
    return np.cumsum(steps, axis=1)


@dataclass
class Contact:
    """One obstacle as the solver sees it in one frame."""

    shape: Shape
    stiffness_n_per_m: float
    viscous_stiffness_n_per_m: float = 0.0
    # Set point of the viscous branch (m of indentation), carried across frames.
    viscous_set_m: float = 0.0
    # Gap (m) between rod and obstacle at the last solution (negative: indented).
    clearance_m: float = 0.0


@dataclass
class Solution:
    """The equilibrium of one frame."""

    q: np.ndarray  # (N,) rad
    points_m: np.ndarray  # (N+1, 2)
    tension_n: tuple[float, float]  # (left, right)
    iterations: int
    penetration_m: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per contact: max R - sd
    force_n: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per contact: sum of point forces
    contact_s_m: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per contact: force-weighted arc length


@dataclass
class _Cache:
    points_m: np.ndarray
    tension_n: tuple[float, float]
    # per contact: None, or (active point indices, indentation m, point force N)
    active: list[tuple[np.ndarray, np.ndarray, np.ndarray] | None]
    clearance_m: list[float]  # per contact: min over points of sd - radius


def _cable(stretch: float, k: float, t_max: float) -> tuple[float, float, float]:
    """Energy (J), tension (N) and its derivative (N/m) of one cable at ``stretch`` m."""
    if stretch <= 0.0:
        return 0.0, 0.0, 0.0
    s_max = t_max / k
    if stretch <= s_max:
        return 0.5 * k * stretch * stretch, k * stretch, k
    return 0.5 * k * s_max * s_max + t_max * (stretch - s_max), t_max, 0.0


def _regime(stretch: float, k: float, t_max: float) -> int:
    return 0 if stretch <= 0.0 else (1 if stretch <= t_max / k else 2)


class Solver:
    """Gauss-Newton equilibrium of ``rod`` under cable strokes and contacts."""

    # An obstacle farther than this from the rod in the last frame is left out
    # of the Newton iterations and only checked at the solution (re-solved
    # with it if the rod went in): the answer is the same, the cost lower.
    broad_phase_m = 2e-4

    def __init__(self, rod: Rod, tol_rad: float = 1e-7, max_iter: int = 50) -> None:
        self.rod = rod
        self.tol = tol_rad
        self.max_iter = max_iter
        n = rod.n_joints
        self._k = rod.stiffness_n_m_per_rad
        self._kdiag = np.diag(self._k)
        self._q0 = rod.rest_angle_rad
        self._lower = np.tri(n + 1, n, -1, dtype=bool)  # point c depends on joint j < c
        self._s = rod.point_s_m
        self._g_tol = float(self._k.min()) * tol_rad
        self._k_scale = contact_scale(rod)
        self.solves = 0
        self.iterations = 0

    def capstan_weights(self, q_prev: np.ndarray) -> np.ndarray:
        """Tension reaching joint j relative to the motor's, (N,), from the wrap of frame ``q_prev``."""
        if self.rod.capstan_mu == 0.0:
            return np.ones(self.rod.n_joints)
        wrap = np.concatenate(([0.0], np.cumsum(np.abs(q_prev))[:-1]))
        return np.exp(-self.rod.capstan_mu * wrap)

    def _cables(self, q: np.ndarray, u: tuple[float, float], w: np.ndarray) -> tuple[tuple[float, float, float], ...]:
        rod = self.rod
        theta = float(w @ q)
        return (
            _cable(u[0] - rod.lever_arm_m * theta, rod.cable_stiffness_n_per_m, rod.max_tension_n),
            _cable(u[1] + rod.lever_arm_m * theta, rod.cable_stiffness_n_per_m, rod.max_tension_n),
        )

    def _regimes(self, q: np.ndarray, u: tuple[float, float], w: np.ndarray) -> tuple[int, int]:
        rod = self.rod
        theta = float(w @ q)
        k, t = rod.cable_stiffness_n_per_m, rod.max_tension_n
        return _regime(u[0] - rod.lever_arm_m * theta, k, t), _regime(u[1] + rod.lever_arm_m * theta, k, t)

    def _eval(
        self, q: np.ndarray, u: tuple[float, float], w: np.ndarray, ww: np.ndarray, contacts: list[Contact]
    ) -> tuple[float, np.ndarray, np.ndarray, _Cache]:
        """Energy (J), gradient (N m, (N,)), Hessian ((N, N)) at ``q``, and what the solution needs."""
        rod = self.rod
        r = rod.lever_arm_m
        dq = q - self._q0
        g = self._k * dq
        e = 0.5 * float(g @ dq)
        h = self._kdiag.copy()
        (el, tl, kl), (er, tr, kr) = self._cables(q, u, w)
        e += el + er
        g += r * (tr - tl) * w
        if kl + kr:
            h += (r * r * (kl + kr)) * ww
        cache = _Cache(points(rod, q), (tl, tr), [], [])
        p = cache.points_m
        for c in contacts:
            sd, n = c.shape.signed_distance(p)
            d = rod.radius_m - sd
            cache.clearance_m.append(-float(d.max()))
            act = np.flatnonzero(d > 0)
            if not act.size:
                cache.active.append(None)
                continue
            da = d[act]
            ks = c.stiffness_n_per_m * self._k_scale
            f = ks * da
            kk = np.full(da.shape, ks)
            e += 0.5 * float(f @ da)
            if c.viscous_stiffness_n_per_m:
                kv = c.viscous_stiffness_n_per_m * self._k_scale
                dv = da - c.viscous_set_m
                on = dv > 0
                dv = np.where(on, dv, 0.0)
                e += 0.5 * kv * float(dv @ dv)
                f = f + kv * dv
                kk = kk + kv * on
            cache.active.append((act, da, f))
            pa, na = p[act], n[act]
            rel = pa[:, None, :] - p[None, :-1, :]  # (m, N, 2): point minus joint pivot
            a = (rel[:, :, 0] * na[:, None, 1] - rel[:, :, 1] * na[:, None, 0]) * self._lower[act]
            g -= f @ a
            h += (a.T * kk) @ a
        return e, g, h, cache

    def solve(
        self,
        strokes_m: tuple[float, float],
        contacts: list[Contact],
        q_init: np.ndarray,
        weights: np.ndarray | None = None,
    ) -> Solution:
        """Equilibrium for cable ``strokes_m`` (left, right) and ``contacts``,
        starting from ``q_init`` (N,) rad; ``weights`` are the capstan weights
        (see :meth:`capstan_weights`; ones without friction). Updates each
        contact's ``clearance_m``."""
        w = np.ones(self.rod.n_joints) if weights is None else weights
        ww = np.outer(w, w)
        near = [c for c in contacts if c.clearance_m < self.broad_phase_m]
        q, cache, it = self._newton(strokes_m, near, q_init, w, ww)
        if len(near) < len(contacts):
            went_in = False
            for c in contacts:
                if c.clearance_m >= self.broad_phase_m:
                    c.clearance_m = float(c.shape.signed_distance(cache.points_m)[0].min()) - self.rod.radius_m
                    went_in |= c.clearance_m < 0
            if went_in:
                q, cache, more = self._newton(strokes_m, contacts, q_init, w, ww)
                it += more
                near = contacts
        for c, clear in zip(near, cache.clearance_m):
            c.clearance_m = clear
        self.solves += 1
        self.iterations += it
        return self._solution(q, cache, contacts, near, it)

    def _newton(
        self, u: tuple[float, float], contacts: list[Contact], q_init: np.ndarray, w: np.ndarray, ww: np.ndarray
    ) -> tuple[np.ndarray, _Cache, int]:
        q = q_init
        e, g, h, cache = self._eval(q, u, w, ww, contacts)
        it = 0
        while it < self.max_iter:
            # H >= K (the rest is positive semi-definite), so |step| <= |g| / min k:
            # below this the next step would be under tol_rad and is skipped.
            if float(np.sqrt(g @ g)) < self._g_tol:
                break
            it += 1
            step = np.linalg.solve(h, -g)
            if not contacts and self._regimes(q, u, w) == self._regimes(q + step, u, w):
                # no contact and no cable going slack or stalling: the energy is
                # quadratic here and the Newton step lands on its minimum
                q = q + step
                (_, tl, _), (_, tr, _) = self._cables(q, u, w)
                return q, _Cache(points(self.rod, q), (tl, tr), [], []), it
            slope = float(g @ step)
            alpha = 1.0
            # Armijo backtracking; a full step is the rule away from contact changes.
            while True:
                q_new = q + alpha * step
                e_new, g_new, h_new, cache_new = self._eval(q_new, u, w, ww, contacts)
                if e_new <= e + 1e-4 * alpha * slope or alpha < 1e-6:
                    break
                alpha *= 0.5
            q, e, g, h, cache = q_new, e_new, g_new, h_new, cache_new
            if float(np.max(np.abs(alpha * step))) < self.tol:
                break
        return q, cache, it

    def _solution(
        self, q: np.ndarray, cache: _Cache, contacts: list[Contact], solved: list[Contact], it: int
    ) -> Solution:
        k = len(contacts)
        pen, force, s_c = np.zeros(k), np.zeros(k), np.full(k, np.nan)
        by_id = {id(c): a for c, a in zip(solved, cache.active)}
        for i, c in enumerate(contacts):
            act = by_id.get(id(c))
            if act is None:
                continue
            idx, da, f = act
            pen[i] = float(da.max())
            force[i] = float(f.sum())
            s_c[i] = float((f @ self._s[idx]) / force[i])
        return Solution(
            q=q, points_m=cache.points_m, tension_n=cache.tension_n, iterations=it,
            penetration_m=pen, force_n=force, contact_s_m=s_c,
        )
