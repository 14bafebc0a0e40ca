"""The force regressor fitted to the force or to its square root, out of fold on
the offline contact samples, for every library and depth of the grid.

The train stage's own search (``training.regression``): the offline samples the
camera labels a contact with a force label, a seeded subset of at most
``model.regression.max_rows``, GroupKFold(``group_folds``) over placements,
``n_estimators`` and ``learning_rate`` of the grid; each fold's regressor fits
the force (``none``) or its square root (``sqrt``: the output is the square of
the clipped sum, as ``learners.regressor`` exports it). Errors on the force
itself: mean and median |error| (N, ``select_by`` reads the mean) and the
median relative error of the contacts above ``evaluate.location.force_min_n``
(0.2 N), the figure issue 13's goal reads. Offline sessions only.

Usage (after ``dvc repro``; about two minutes):
    python analysis/force_transform.py [--out reports/analysis/force_transform.json]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from contactguard import paths
from contactguard.config import load_params
from contactguard.io import write_json_atomically
from contactguard.learners.base import Knobs
from contactguard.training.regression import out_of_fold, target_rows
from contactguard.tuning.data import load_offline, sample_rows

LIBRARIES = ("sklearn_gbm", "sklearn_hist", "xgboost", "lightgbm")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=paths.REPORTS / "analysis" / "force_transform.json")
    args = ap.parse_args(argv)
    params = load_params()
    cfg, seed = params.model.regression, params.seed
    min_n = params.evaluate.location.force_min_n
    data = load_offline(paths.OFFLINE)
    rows = target_rows(data, "gt_force_n")
    X, y, groups = data.X_targets[rows], data.targets["gt_force_n"][rows], data.groups[rows]  # type: ignore[index]
    sub = sample_rows(len(y), cfg.max_rows, seed)
    X, y, groups = X[sub], y[sub], groups[sub]
    big = y > min_n
    results: list[dict[str, Any]] = []
    for library in LIBRARIES:
        for depth in cfg.max_depth:
            for transform in ("none", "sqrt"):
                knobs = Knobs(n_estimators=cfg.n_estimators[0], max_depth=depth, learning_rate=cfg.learning_rate[0])
                err = np.abs(out_of_fold(library, knobs, X, y, groups, cfg, seed, 1, transform) - y)
                row = {
                    "library": library, "max_depth": depth, "transform": transform, "n": int(len(y)),
                    "mean_abs_n": float(err.mean()), "median_abs_n": float(np.median(err)),
                    "median_abs_pct_above_min": float(100 * np.median(err[big] / y[big])),
                }
                results.append(row)
                print(
                    f"{library:12s} depth {depth} {transform:4s}: mean |error| {row['mean_abs_n']:.3f} N, median "
                    f"{row['median_abs_n']:.3f} N, median {row['median_abs_pct_above_min']:.1f} % above {min_n:g} N",
                    flush=True,
                )
    write_json_atomically({"rows": int(len(y)), "force_min_n": min_n, "folds": cfg.group_folds, "results": results}, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
