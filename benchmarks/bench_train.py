"""Training speed and accuracy of every library on the paper's Table 1 grid.

Measured in one run on one dataset, per library:
  - the wall time of the paper's Table 1 grid: 12 configurations
    (learning_rate {0.2,0.6,1} x max_features {all,log2} x subsample {1,0.2},
    at n_estimators=500, max_depth=3, the paper's stage-1 choice) x 4 shuffled
    folds = 48 fits, one after another;
  - the best configuration by the paper's rule and its k-fold mean ± std;
  - at that configuration: the fit time on 75 % of the rows and the accuracy
    on the other 25 % (random rows, as k-fold), and on one held-out placement;
  - the speed-up over sklearn's GradientBoostingClassifier on the grid and the
    gap to sklearn's best CV accuracy (goal: >= 40x within 0.5 points).

sklearn's GBM runs as in the paper: one fit after another on one core (it
has no threads). The other libraries run the same 48 fits as the tune stage's
Dask backend does: --workers fits at a time (default: the machine's cores),
--threads each (default 1; one thread per fit scales better than two threads
per fit for 43k rows, and does not suffer when the cores are shared). The
report also gives a like-for-like figure: the speed-up over sklearn's time
divided by --workers, i.e. as if sklearn's fits had been perfectly parallel.

Usage:
  python benchmarks/bench_train.py                       # offline.parquet if present, else synthetic
  python benchmarks/bench_train.py --data synthetic --rows 57000
  python benchmarks/bench_train.py --data offline --libraries xgboost lightgbm
Writes reports/bench/train.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from contactguard import paths
from contactguard.learners import LIBRARIES, build
from contactguard.tuning.config import CVConfig, Stage2Grid
from contactguard.tuning.cv import kfold
from contactguard.tuning.data import OfflineData, from_frame, load_offline
from contactguard.tuning.backends import DaskExecutor
from contactguard.tuning.search import LocalExecutor, choose, evaluate, stage2_configs

# the synthetic generators live with the tests (tests/support), not in the package
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

PAPER_GRID = Stage2Grid(learning_rate=[0.2, 0.6, 1.0], max_features=["all", "log2"], subsample=[1.0, 0.2])
PAPER_ROWS = 57000  # the paper's offline dataset
GOAL_SPEEDUP = 40.0
GOAL_GAP_POINTS = 0.5


def load_data(kind: str, rows: int, seed: int) -> tuple[OfflineData, dict[str, Any]]:
    if kind == "auto":
        kind = "offline" if paths.OFFLINE.exists() else "synthetic"
    if kind == "offline":
        data = load_offline(paths.OFFLINE)
        features = {"features": data.spec.get("features"), "feature_columns": data.feature_columns}
        return data, {"kind": "offline", "path": str(paths.OFFLINE), "data_hash": data.data_hash, **features}
    from support.tuning import make_offline

    placements = 5
    df, spec = make_offline(n_placements=placements, duration_s=rows / placements / 100.0, seed=seed)
    data = from_frame(df, spec, "synthetic")
    return data, {"kind": "synthetic", "generator": "tests/support/tuning.py make_offline", "placements": placements, "seed": seed}


def run_grid(library: str, data: OfflineData, folds: dict[str, Any], configs: list[Any], workers: int, n_threads: int, seed: int) -> tuple[list[Any], float]:
    if workers <= 1:
        t0 = time.perf_counter()
        results = evaluate(library, configs, folds, LocalExecutor(data.X, data.y, folds), seed, n_threads, stage=2, kinds=("kfold",))
        return results, time.perf_counter() - t0
    from distributed import Client, LocalCluster

    with (
        LocalCluster(n_workers=workers, threads_per_worker=1, processes=False, dashboard_address=None) as cluster,
        Client(cluster) as client,
    ):
        # the cluster's start and the data's scatter are part of the wall time
        t0 = time.perf_counter()
        ex = DaskExecutor(client, data.X, data.y, folds)
        results = evaluate(library, configs, folds, ex, seed, n_threads, stage=2, kinds=("kfold",))
        return results, time.perf_counter() - t0


def bench_library(
    library: str, data: OfflineData, n_estimators: int, max_depth: int, workers: int, threads: int, seed: int
) -> dict[str, Any]:
    if library == "sklearn_gbm":
        workers, n_threads = 1, 1
    else:
        n_threads = threads
    folds = {"kfold": kfold(len(data.y), CVConfig(k=4, shuffle=True), seed)}
    configs = stage2_configs(PAPER_GRID, n_estimators, max_depth)
    results, grid_wall = run_grid(library, data, folds, configs, workers, n_threads, seed)
    best = choose(results, "kfold")

    rng = np.random.default_rng(seed)
    test = rng.random(len(data.y)) < 0.25
    # the single fit gets every core (sklearn's GBM cannot use them)
    fit_threads = 1 if library == "sklearn_gbm" else max(threads, workers)
    learner = build(library, best.knobs, seed=seed, n_threads=fit_threads)
    t0 = time.perf_counter()
    learner.fit(data.X[~test], data.y[~test])
    fit_time = time.perf_counter() - t0
    t0 = time.perf_counter()
    p = learner.predict_proba(data.X[test])
    predict_time = time.perf_counter() - t0
    held_group = sorted(set(data.groups))[-1]
    in_group = data.groups == held_group
    p_group = build(library, best.knobs, seed=seed, n_threads=fit_threads).fit(data.X[~in_group], data.y[~in_group]).predict_proba(data.X[in_group])
    return {
        "library": library,
        "grid_workers": workers,
        "grid_threads_per_fit": n_threads,
        "fit_threads": fit_threads,
        "grid_wall_time_s": grid_wall,
        "grid_fits": len(configs) * len(folds["kfold"]),
        "chosen": best.knobs.to_dict(),
        "cv_mean": best.scores["kfold"].mean,
        "cv_std": best.scores["kfold"].std,
        "fit_time_s": fit_time,
        "predict_time_s": predict_time,
        "heldout_accuracy": float(np.mean((p >= 0.5) == data.y[test])),
        "heldout_rows": int(test.sum()),
        "heldout_placement": held_group,
        "heldout_placement_accuracy": float(np.mean((p_group >= 0.5) == data.y[in_group])),
        "table": [
            {"params": r.knobs.to_dict(), "mean": r.scores["kfold"].mean, "std": r.scores["kfold"].std, "fit_time_s": r.fit_time_s}
            for r in results
        ],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", choices=["auto", "synthetic", "offline"], default="auto")
    ap.add_argument("--rows", type=int, default=PAPER_ROWS, help="synthetic rows (default: the paper's 57000)")
    ap.add_argument("--libraries", nargs="+", default=list(LIBRARIES), choices=LIBRARIES)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2, help="fits at a time (not sklearn_gbm)")
    ap.add_argument("--threads", type=int, default=1, help="threads per fit in the grid (not sklearn_gbm)")
    ap.add_argument("--n-estimators", type=int, default=500)
    ap.add_argument("--max-depth", type=int, default=3)
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--out", type=Path, default=paths.BENCH / "train.json")
    args = ap.parse_args(argv)

    data, source = load_data(args.data, args.rows, args.seed)
    print(f"data: {source['kind']}, {len(data.y)} rows x {data.X.shape[1]} features, {len(set(data.groups))} placements", flush=True)
    load_before = os.getloadavg()
    t_start = time.perf_counter()
    per_lib = []
    for lib in args.libraries:
        r = bench_library(lib, data, args.n_estimators, args.max_depth, args.workers, args.threads, args.seed)
        per_lib.append(r)
        print(
            f"{lib:13s} grid {r['grid_wall_time_s']:8.1f} s | best CV {100 * r['cv_mean']:.2f} ± {100 * r['cv_std']:.2f} % "
            f"{r['chosen']} | fit {r['fit_time_s']:.2f} s | held-out {100 * r['heldout_accuracy']:.2f} % "
            f"(placement {r['heldout_placement']}: {100 * r['heldout_placement_accuracy']:.2f} %)",
            flush=True,
        )
    base = next((r for r in per_lib if r["library"] == "sklearn_gbm"), None)
    for r in per_lib:
        if base is not None:
            r["speedup_vs_sklearn_gbm"] = base["grid_wall_time_s"] / r["grid_wall_time_s"]
            r["speedup_vs_sklearn_gbm_if_parallel"] = base["grid_wall_time_s"] / r["grid_workers"] / r["grid_wall_time_s"]
            r["fit_speedup_vs_sklearn_gbm"] = base["fit_time_s"] / r["fit_time_s"]
            r["cv_gap_points_vs_sklearn_gbm"] = 100 * (base["cv_mean"] - r["cv_mean"])
            r["meets_goal"] = bool(
                r["library"] != "sklearn_gbm"
                and r["speedup_vs_sklearn_gbm"] >= GOAL_SPEEDUP
                and r["cv_gap_points_vs_sklearn_gbm"] <= GOAL_GAP_POINTS
            )
    out = {
        "benchmark": "train",
        "what": "paper Table 1 grid (12 configs x 4 shuffled folds) per library; fit and held-out accuracy at the chosen config",
        "data": source | {"rows": int(len(data.y)), "n_features": int(data.X.shape[1]), "collision_fraction": float(data.y.mean())},
        "grid": {"n_estimators": args.n_estimators, "max_depth": args.max_depth, **PAPER_GRID.model_dump(), "k": 4},
        "machine": {
            "cpu_count": os.cpu_count(),
            "platform": platform.platform(),
            "python": sys.version.split()[0],
            "load_average_before": load_before,
            "load_average_after": os.getloadavg(),
        },
        "goal": {"speedup": GOAL_SPEEDUP, "max_cv_gap_points": GOAL_GAP_POINTS},
        "wall_time_s": time.perf_counter() - t_start,
        "libraries": per_lib,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(out, indent=2) + "\n")
    os.replace(tmp, args.out)
    if base is not None:
        for r in per_lib:
            if r["library"] != "sklearn_gbm":
                print(
                    f"{r['library']:13s} speed-up {r['speedup_vs_sklearn_gbm']:6.1f}x "
                    f"({r['speedup_vs_sklearn_gbm_if_parallel']:.1f}x vs sklearn ideally parallel), CV gap {r['cv_gap_points_vs_sklearn_gbm']:+.2f} points "
                    f"-> goal {'met' if r['meets_goal'] else 'NOT met'}"
                )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
