"""The rod's mechanics: free bends, contact with hard and soft obstacles, and
the compiled kernel against the numpy reference."""

from __future__ import annotations

import numpy as np
import pytest

from contactguard.rig.config import SimConfig
from contactguard.rig.geometry import Capsule, RoundedBox, rod_penetration
from contactguard.rig.kernel import _sd, shape_row
from contactguard.rig.mechanics import Contact, Solver, build_rod, contact_scale, vertices
from contactguard.rig.scenarios import Rig
from contactguard.rig.simulator import solve_plan

from .conftest import obstacle_at_bend, sweep_plan, tiny_config

TIMES = np.arange(0.0, 4.0, 0.01)


def test_uniform_free_bend_is_the_analytic_constant_curvature_arc() -> None:
    # given a rod of uniform stiffness, no rest bend and no friction
    cfg = tiny_config()
    cfg = SimConfig.model_validate(
        cfg.model_dump()
        | {"rod": cfg.rod.model_dump() | {"distal_stiffening": 0.0, "stiffness_spread": 0.0, "rest_angle_spread_deg": 0.0},
           "cables": cfg.cables.model_dump() | {"capstan_mu": 0.0}}
    )
    rod = build_rod(cfg, np.random.default_rng(0))
    solver = Solver(rod, tol_rad=1e-12)
    # when the cables command a 70 degree bend
    sol = solver.solve(rod.strokes_m(np.deg2rad(70.0)), [], np.zeros(rod.n_joints))
    # then every joint turns by the same angle and the shape lies on the arc
    assert np.ptp(sol.q) < 1e-12
    theta = sol.q.sum()
    assert np.deg2rad(40.0) < theta < np.deg2rad(70.0)  # the cables stretch: less than commanded
    kappa = theta / rod.length_m
    s = rod.point_s_m
    arc = np.stack([(np.cos(kappa * s) - 1.0) / kappa, np.sin(kappa * s) / kappa], axis=1)
    err = np.hypot(*(sol.points_m - arc).T).max()
    assert err < 5e-6  # midpoint rule, O(h^2): microns on a 35 mm rod


def test_default_rod_is_not_constant_curvature(rig: Rig) -> None:
    # the distal part is stiffer: a free bend curves less toward the tip
    k = int(np.argmin(np.abs(rig.free_bend_rad - np.deg2rad(60.0))))
    p = rig.free_points_m[k]
    heading = np.unwrap(np.arctan2(np.diff(p[:, 1]), np.diff(p[:, 0])))
    turn = np.abs(np.diff(heading))
    n = len(turn)
    assert turn[: n // 3].mean() > 1.2 * turn[-n // 3 :].mean()


def test_free_bending_makes_no_contact(cfg: SimConfig, rig: Rig) -> None:
    far = Capsule((0.03, 0.0), (0.03, 0.01), 5e-3)  # beside the mount, out of reach of a left bend
    solved = solve_plan(sweep_plan(far, "abs", 80.0), cfg, rig, TIMES)
    assert solved.force_n.max() == 0.0 and solved.penetration_m.max() == 0.0
    assert np.isnan(solved.contact_s_m).all()
    tip = solved.points_m[:, -1]
    assert tip[:, 0].min() < -0.015  # it did bend (to the left)


def _sweep(cfg: SimConfig, rig: Rig, material: str, to_deg: float) -> tuple[np.ndarray, np.ndarray, Capsule]:
    obstacle = obstacle_at_bend(rig, 40.0)
    solved = solve_plan(sweep_plan(obstacle, material, to_deg), cfg, rig, TIMES)
    dense = np.array([rod_penetration(np.vstack([[0.0, 0.0], p]), rig.rod.radius_m, obstacle) for p in solved.points_m])
    return solved.penetration_m, dense, obstacle


def test_rigid_obstacle_is_never_penetrated_by_more_than_0_1_mm(cfg: SimConfig, rig: Rig) -> None:
    # when the CM is driven far past first contact, until a cable's motor stalls
    pen, dense, _ = _sweep(cfg, rig, "abs", 95.0)
    solved = solve_plan(sweep_plan(obstacle_at_bend(rig, 40.0), "abs", 95.0), cfg, rig, TIMES)
    assert solved.tension_n.max() == pytest.approx(cfg.cables.max_tension_n)
    # then it touched, and neither the solver's points nor a dense check of the tube go deeper than 0.1 mm
    assert (pen > 0).mean() > 0.2
    assert pen.max() < 1e-4
    assert dense.max() < 1e-4


def test_soft_obstacle_is_indented_more_than_rigid(cfg: SimConfig, rig: Rig) -> None:
    hard, _, _ = _sweep(cfg, rig, "abs", 70.0)
    soft, _, _ = _sweep(cfg, rig, "gelatin", 70.0)
    foam, _, _ = _sweep(cfg, rig, "foam", 70.0)
    assert soft.max() > 20 * hard.max()
    assert foam.max() > soft.max()  # foam is the softest material at equilibrium
    assert soft.max() > 5e-4


@pytest.mark.parametrize(("material", "hysteretic"), [("foam", True), ("gelatin", False)])
def test_foam_is_hysteretic_and_gelatin_elastic(cfg: SimConfig, rig: Rig, material: str, hysteretic: bool) -> None:
    # at the same commanded bend, foam pushes back harder on the way in than
    # on the way out (its viscous branch lags); gelatin's loop closes
    from contactguard.rig.scenarios import command_profile

    plan = sweep_plan(obstacle_at_bend(rig, 40.0), material, 70.0, duration_s=8.0)
    times = np.arange(0.0, 8.0, 0.01)  # in, hold 1 s, and out again
    solved = solve_plan(plan, cfg, rig, times)
    cmd = np.rad2deg(command_profile(plan.strokes, times))
    peak = int(np.argmax(cmd))
    level = 60.0
    i_in = int(np.argmin(np.abs(cmd[:peak] - level)))
    i_out = peak + int(np.argmin(np.abs(cmd[peak:] - level)))
    f_in, f_out = solved.force_n[i_in], solved.force_n[i_out]
    assert f_in > 0 and f_out > 0
    if hysteretic:
        assert f_in > 1.1 * f_out
    else:
        assert f_in == pytest.approx(f_out, rel=0.03)


def test_kernel_matches_the_numpy_reference_solver(cfg: SimConfig, rig: Rig) -> None:
    obstacle = obstacle_at_bend(rig, 40.0)
    plan = sweep_plan(obstacle, "gelatin", 70.0)
    times = TIMES[:250]
    solved = solve_plan(plan, cfg, rig, times)
    rod = rig.rod
    solver = Solver(rod, cfg.solver.tol_rad, cfg.solver.max_iter)
    from contactguard.rig.scenarios import command_profile

    u = rod.strokes_m(command_profile(plan.strokes, times))
    q = np.zeros(rod.n_joints)
    contact = Contact(obstacle, cfg.materials["gelatin"].stiffness_n_per_m)
    worst = 0.0
    for i in range(len(times)):
        sol = solver.solve((u[0][i], u[1][i]), [contact], q, solver.capstan_weights(q))
        q = sol.q
        worst = max(worst, float(np.abs(q - solved.q[i]).max()))
        assert sol.force_n[0] == pytest.approx(solved.force_n[i], rel=1e-5, abs=1e-9)
    assert worst < 1e-8
    assert solved.force_n.max() > 0
    assert contact_scale(rod) == pytest.approx(rod.length_m / rod.n_joints / 1e-3)


@pytest.mark.parametrize(
    "shape",
    [
        Capsule((0.01, 0.02), (-0.004, 0.031), 5e-3),
        Capsule((0.01, 0.02), (0.01, 0.02), 4e-3),
        RoundedBox((0.012, 0.025), (0.009, 0.006), 0.7, 2e-3),
    ],
)
def test_distance_gradients_are_exact(shape: Capsule | RoundedBox) -> None:
    # the normal is the gradient of the distance (Newton stalls otherwise), and
    # the compiled distance is the same function
    rng = np.random.default_rng(3)
    p = rng.uniform([-0.01, 0.0], [0.03, 0.045], size=(400, 2))
    sd, n = shape.signed_distance(p)
    eps = 1e-8
    fd = np.stack(
        [
            (shape.signed_distance(p + [eps, 0])[0] - shape.signed_distance(p - [eps, 0])[0]) / (2 * eps),
            (shape.signed_distance(p + [0, eps])[0] - shape.signed_distance(p - [0, eps])[0]) / (2 * eps),
        ],
        axis=1,
    )
    near_kink = np.abs(sd) > 1e-6  # finite differences straddle no kink off the medial axis
    smooth = near_kink & (np.abs(fd - n).max(axis=1) < 1e-3)
    assert smooth.mean() > 0.95
    assert np.abs(fd[smooth] - n[smooth]).max() < 1e-5
    assert np.allclose(np.hypot(n[:, 0], n[:, 1]), 1.0)
    row = shape_row(shape)
    compiled = np.array([_sd(row, float(x), float(y)) for x, y in p])
    assert np.allclose(compiled[:, 0], sd, atol=1e-15)
    assert np.allclose(compiled[:, 1:], n, atol=1e-12)


def test_vertices_start_at_the_base(rig: Rig) -> None:
    v = vertices(rig.rod, np.zeros(rig.rod.n_joints))
    assert np.allclose(v[0], 0.0) and np.allclose(v[-1], [0.0, rig.rod.length_m])
