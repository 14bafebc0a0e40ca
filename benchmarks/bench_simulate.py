"""Speed of the rig simulator: quasi-static solves per second (compiled kernel,
and the numpy reference solver for comparison) and the wall time of the whole
default dataset (solving, rendering, encoding, writing MCAP) with the
configured workers. Writes reports/bench/simulate.json and prints it.

Usage: python benchmarks/bench_simulate.py [--skip-dataset]
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import contactguard.config  # noqa: F401  (section models in order)
from contactguard import paths
from contactguard.config import load_params
from contactguard.io import write_json_atomically
from contactguard.rig.mechanics import Contact, Solver
from contactguard.rig.scenarios import build_rig, command_profile, plan_sessions
from contactguard.rig.simulator import generate, solve_plan


def solves_per_second(seconds_of_session: float = 60.0) -> dict[str, float]:
    """Solve the first offline session's first ``seconds_of_session`` at 100 Hz."""
    cfg = load_params().sim
    rig = build_rig(cfg)  # compiles (or loads) the kernel
    plan = plan_sessions(cfg.model_copy(update={"placements": 1, "unseen": []}), rig)[0]
    times = np.arange(0.0, seconds_of_session, 0.01)
    t0 = time.perf_counter()
    solved = solve_plan(plan, cfg, rig, times)
    kernel_s = time.perf_counter() - t0
    contact = float((solved.force_n > 0).mean())
    # the numpy reference on the first 10 s of the same frames
    rod = rig.rod
    n_ref = min(len(times), 1000)
    u = rod.strokes_m(command_profile(plan.strokes, times[:n_ref]))
    solver = Solver(rod, cfg.solver.tol_rad, cfg.solver.max_iter)
    obstacle = Contact(plan.obstacle, cfg.materials[plan.material].stiffness_n_per_m)
    q = np.zeros(rod.n_joints)
    t0 = time.perf_counter()
    for i in range(n_ref):
        q = solver.solve((u[0][i], u[1][i]), [obstacle], q, solver.capstan_weights(q)).q
    numpy_s = time.perf_counter() - t0
    return {
        "solves_per_s": len(times) / kernel_s,
        "numpy_reference_solves_per_s": n_ref / numpy_s,
        "solve_contact_fraction": contact,
        "newton_iterations_per_solve": float(solved.iterations.mean()),
        "n_joints": rod.n_joints,
    }


def default_dataset() -> dict[str, float]:
    cfg = load_params().sim
    with tempfile.TemporaryDirectory(prefix="bench-sim-") as tmp:
        summary = generate(cfg, Path(tmp), "mcap")
    return {
        "offline_samples": summary["offline_samples"],
        "unseen_samples": summary["unseen_samples"],
        "frames": summary["frames"],
        "bytes": summary["bytes"],
        "wall_s": summary["wall_s"],
        "workers": summary["workers"],
        "dataset_solves": summary["solves"],
        "dataset_solves_per_cpu_s": summary["solves_per_s"],
        "solve_cpu_s": summary["solve_s"],
        "render_cpu_s": summary["render_s"],
        "write_cpu_s": sum(r["write_s"] for r in summary["sessions"]),
        "offline_contact_fraction": summary["offline"]["contact_fraction"],
        "offline_lost_peak_fraction": summary["offline"]["lost_peak_fraction"],
        "unseen_contact_fraction": {m: r["contact_fraction"] for m, r in summary["unseen"].items()},
    }


def main(argv: list[str]) -> int:
    result: dict[str, object] = solves_per_second()
    if "--skip-dataset" not in argv:
        result |= default_dataset()
    out = paths.BENCH / "simulate.json"
    write_json_atomically(result, out)
    print(json.dumps(result, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
