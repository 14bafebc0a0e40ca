"""The location figures of the experiments that docs/evaluation.md and
docs/training.md quote, read from their refs into one committed report.

``dvc exp run --temp`` keeps an experiment's outputs in its git ref
(``refs/exps/...``), not in the workspace; this gathers, for each experiment
named on the command line, every library's unseen location error against
the truth (overall and by kind, median and p90 with their 95 % intervals),
the winner and the parameters it was run with, so that the figures quoted
from those runs are in a file. The experiments of the eleventh session:

    dvc exp run --temp -n seed10-blind -S sim.seed=10
    dvc exp run --temp -n seed10-trees -S sim.seed=10 \\
        -S model.regression.location_baseline=none -S model.regression.select_rule=min
    dvc exp run --temp -n baseline-trees -S model.regression.select_rule=min

Usage (after those runs, in the same clone):
    python analysis/location_experiments.py seed10-blind seed10-trees baseline-trees \\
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
        libraries = {}
        for library, m in metrics.items():
            loc = (m.get("location") or {}).get("ground_truth") if isinstance(m, dict) else None
            if not loc:
                continue
            libraries[library] = {"overall": _figures(loc["overall"]), "by_kind": {k: _figures(v) for k, v in loc["by_kind"].items()}}
        regression = params["model"]["regression"]
        out[name] = {
            "ref": ref, "winner": promotion.get("winner"), "sim_seed": params["sim"]["seed"],
            "location_baseline": regression.get("location_baseline", "none"), "select_rule": regression.get("select_rule", "min"),
            "location_vs_truth": libraries,
        }
        w = promotion.get("winner")
        if w in libraries:
            o = libraries[w]["overall"]
            print(f"{name}: winner {w}, median {o['median_abs_mm']:.2f} mm, p90 {o['p90_abs_mm']:.2f}")
    write_json_atomically(out, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
