"""The location and force figures of the experiments that docs/evaluation.md
and docs/training.md quote, read from their refs into one committed report.

``dvc exp run --temp`` keeps an experiment's outputs in its git ref
(``refs/exps/...``), not in the workspace; this gathers, for each experiment
named on the command line, every library's unseen location error against
the truth (overall and by kind, median and p90 with their 95 % intervals)
and its force error (the median relative error above 0.2 N with its
interval, and its mean, overall and by kind), the winner and the parameters
it was run with, so that the figures quoted from those runs are in a file.
The experiments of the eleventh session:

    dvc exp run --temp -n seed10-blind -S sim.seed=10
    dvc exp run --temp -n seed10-trees -S sim.seed=10 \\
        -S model.regression.location_baseline=none -S model.regression.select_rule=min
    dvc exp run --temp -n baseline-trees -S model.regression.select_rule=min

and of the twelfth (the force's magnitude baseline on a rig drawn after it,
and on the eleventh's):

    dvc exp run --temp -n seed11-blind -S sim.seed=11
    dvc exp run --temp -n seed11-trees -S sim.seed=11 -S model.regression.force_baseline=none
    dvc exp run --temp -n seed10-force -S sim.seed=10
    # after the location baseline's row weights (model.regression.baseline_weight)
    dvc exp run --temp -n seed10-weighted -S sim.seed=10
    dvc exp run --temp -n seed11-weighted -S sim.seed=11

and of the thirteenth (the transfer check and the clip, then the cubic cable map):

    dvc exp run --temp -n seed10-transfer -S sim.seed=10
    dvc exp run --temp -n seed10-cubic -S sim.seed=10
    dvc exp run --temp -n seed11-cubic -S sim.seed=11

Usage (after those runs, in the same clone):
    python analysis/location_experiments.py seed10-blind seed10-trees baseline-trees seed10-force seed11-blind seed11-trees \\
        seed10-weighted seed11-weighted seed10-transfer seed10-cubic seed11-cubic \\
        [--out reports/analysis/location_experiments.json]
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path
from typing import Any

import yaml

from contactguard import paths
from contactguard.io import write_json_atomically


def _ref(name: str) -> str:
    refs = subprocess.run(["git", "for-each-ref", "--format=%(refname)", "refs/exps"], check=True, capture_output=True, text=True).stdout.split()
    found = [r for r in refs if r.rsplit("/", 1)[-1] == name]
    if len(found) != 1:
        raise SystemExit(f"location_experiments: {len(found)} experiment refs named {name!r} (git for-each-ref refs/exps); run it first, or name one")
    return found[0]


def _show(ref: str, path: str) -> Any:
    return json.loads(subprocess.run(["git", "show", f"{ref}:{path}"], check=True, capture_output=True, text=True).stdout)


def _figures(block: dict[str, Any]) -> dict[str, Any]:
    keys = ("n", "events", "median_abs_mm", "median_abs_mm_ci95", "p90_abs_mm", "p90_abs_mm_ci95")
    return {k: block.get(k) for k in keys}


def _force(block: dict[str, Any]) -> dict[str, Any]:
    rel = block.get("relative") or {}
    return {"n": block.get("n"), "events": block.get("events"), "median_abs_n": block.get("median_abs_n"),
            "median_abs_pct": rel.get("median_abs_pct"), "median_abs_pct_ci95": rel.get("median_abs_pct_ci95"), "mean_pct": rel.get("mean_pct")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("experiments", nargs="+")
    ap.add_argument("--out", type=Path, default=paths.REPORTS / "analysis" / "location_experiments.json")
    args = ap.parse_args(argv)
    out: dict[str, Any] = {}
    for name in args.experiments:
        ref = _ref(name)
        metrics = _show(ref, "reports/metrics.json")
        promotion = _show(ref, "reports/promotion.json")
        params = yaml.safe_load(subprocess.run(["git", "show", f"{ref}:params.yaml"], check=True, capture_output=True, text=True).stdout)
        libraries, forces = {}, {}
        for library, m in metrics.items():
            loc = (m.get("location") or {}).get("ground_truth") if isinstance(m, dict) else None
            if not loc:
                continue
            libraries[library] = {"overall": _figures(loc["overall"]), "by_kind": {k: _figures(v) for k, v in loc["by_kind"].items()}}
            force = (m.get("location") or {}).get("force")
            if force:
                forces[library] = {"overall": _force(force["overall"]), "by_kind": {k: _force(v) for k, v in force["by_kind"].items()}}
        regression = params["model"]["regression"]
        out[name] = {
            "ref": ref, "winner": promotion.get("winner"), "sim_seed": params["sim"]["seed"],
            "location_baseline": regression.get("location_baseline", "none"), "select_rule": regression.get("select_rule", "min"),
            "force_baseline": regression.get("force_baseline", "none"), "baseline_weight": regression.get("baseline_weight", "none"),
            "location_vs_truth": libraries, "force_vs_truth": forces,
        }
        w = promotion.get("winner")
        if w in libraries:
            o = libraries[w]["overall"]
            f = forces.get(w, {}).get("overall", {})
            force = f", force {f['median_abs_pct']:.1f} %" if f.get("median_abs_pct") is not None else ""
            print(f"{name}: winner {w}, median {o['median_abs_mm']:.2f} mm, p90 {o['p90_abs_mm']:.2f}{force}")
    write_json_atomically(out, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
