"""The force regressor with and without its magnitude baseline, out of fold on
the offline contact samples, for every library and depth of the grid.

The train stage's own search (``training.regression``): the offline samples the
camera labels a contact with a finite force label, a seeded subset of at most
``model.regression.max_rows``, GroupKFold(``group_folds``) over placements,
the grid's ``n_estimators`` and ``learning_rate``, the force's square root as
the trees' target (``force_transform``). Each fold's regressor is the trees
alone (``none``) or the trees correcting the magnitude baseline
(``residual_magnitude``: the cable residuals' magnitude to the power 0.5 times
a ridge-fitted polynomial of their profile, ``learners.baseline``); also the
baseline alone for degrees 1-3 and three ridge strengths (where the default's
degree comes from), and per library what ``select_rule`` keeps of the
baseline alone and the trees on it.

Then a test of what the unseen sessions ask of it, on the offline contacts
alone: fitted on the contacts below ``--split`` N and asked for those above
(the hand presses harder than any offline contact), the baseline against the
trees alone.

Errors in N (``mean_abs``, what the search reads) and relative, for forces
above ``evaluate.location.force_min_n`` (the issue's goal is a median of 10 %).
Offline sessions only.

Usage (after ``dvc repro``; about two minutes on two cores):
    python analysis/force_baseline.py [--split 2.0] [--out reports/analysis/force_baseline.json]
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
from contactguard.learners.regressor import Regressor
from contactguard.training.regression import baseline_of, choose, error_stats, fold_of, out_of_fold, target_rows
from contactguard.tuning.data import load_offline, sample_rows

LIBRARIES = ("sklearn_gbm", "sklearn_hist", "xgboost", "lightgbm")
BANDS_N = ((0.2, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, np.inf))


def relative(pred: np.ndarray, y: np.ndarray, min_n: float) -> dict[str, Any]:
    """The median |relative error| (%) above ``min_n``, overall and per force band."""
    def median(ok: np.ndarray) -> float | None:
        return float(np.median(np.abs(pred[ok] - y[ok]) / y[ok]) * 100) if ok.any() else None

    return {
        "median_abs_pct": median(y > min_n),
        "mean_pct": float(np.mean((pred[y > min_n] - y[y > min_n]) / y[y > min_n]) * 100),
        "by_force_n": {f"{lo:g}-{hi:g}": median((y >= max(lo, min_n)) & (y < hi)) for lo, hi in BANDS_N},
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", type=float, default=2.0, help="N: fit below, test above (the extrapolation test)")
    ap.add_argument("--out", type=Path, default=paths.REPORTS / "analysis" / "force_baseline.json")
    args = ap.parse_args(argv)
    params = load_params()
    cfg, seed, threads = params.model.regression, params.seed, params.model.n_threads
    min_n = params.evaluate.location.force_min_n
    data = load_offline(paths.OFFLINE)
    columns = data.feature_columns + data.regressor_columns
    cfg_on = cfg.model_copy(update={"force_baseline": "residual_magnitude"})
    baseline, info = baseline_of("force", columns, cfg_on)
    if baseline is None:
        raise SystemExit(f"force_baseline: no baseline ({info.get('why')}); run with align.features.actuation_signals=[cable_residual]")
    if "gt_force_n" not in data.targets:  # type: ignore[operator]
        raise SystemExit("force_baseline: the offline sessions have no force label (source.topics.force)")
    rows = target_rows(data, "gt_force_n")
    X, y, groups = data.X_targets[rows], data.targets["gt_force_n"][rows], data.groups[rows]  # type: ignore[index]
    sub = sample_rows(len(y), cfg.max_rows, seed)
    X, y, groups = X[sub], y[sub], groups[sub]
    fold = fold_of(groups, cfg)
    transform = cfg.force_transform

    def stats(pred: np.ndarray) -> dict[str, Any]:
        return {
            "error_n": error_stats(pred - y),
            "relative": relative(pred, y, min_n),
            "folds": [error_stats(pred[fold == k] - y[fold == k])[cfg.select_by] for k in range(int(fold.max()) + 1)],
        }

    def show(label: str, row: dict[str, Any]) -> None:
        e, r = row["error_n"], row["relative"]
        print(f"{label:36s}: mean |error| {e['mean_abs']:.3f} N, median {r['median_abs_pct']:.1f} % above {min_n:g} N, "
              f"folds {np.round(row['folds'], 3).tolist()}", flush=True)

    first = Knobs(n_estimators=cfg.n_estimators[0], max_depth=cfg.max_depth[0], learning_rate=cfg.learning_rate[0])
    alone: list[dict[str, Any]] = []
    default_alone: dict[str, Any] = {}
    for degree in (1, 2, 3):
        for alpha in (0.1, 1.0, 10.0):
            b = baseline_of("force", columns, cfg_on.model_copy(update={"force_baseline_degree": degree, "baseline_alpha": alpha}))[0]
            pred = out_of_fold("sklearn_gbm", first, X, y, groups, cfg, seed, threads, transform, b, trees=False)
            row = {"degree": degree, "alpha": alpha, **stats(pred)}
            alone.append(row)
            if (degree, alpha) == (cfg_on.force_baseline_degree, cfg_on.baseline_alpha):
                default_alone = row
            show(f"baseline alone, degree {degree}, alpha {alpha:g}", row)
    results: list[dict[str, Any]] = []
    for library in LIBRARIES:
        for depth in cfg.max_depth:
            knobs = Knobs(n_estimators=cfg.n_estimators[0], max_depth=depth, learning_rate=cfg.learning_rate[0])
            for variant in ("none", "residual_magnitude"):
                pred = out_of_fold(library, knobs, X, y, groups, cfg, seed, threads, transform, baseline if variant != "none" else None)
                row = {"library": library, "max_depth": depth, "variant": variant, **stats(pred)}
                results.append(row)
                show(f"{library} depth {depth} {variant}", row)
    rule: dict[str, Any] = {}
    for library in LIBRARIES:
        search = [{"label": "the baseline alone", "complexity": 0, "folds": default_alone["folds"], "out_of_fold": default_alone["error_n"]}]
        search += [
            {"label": f"depth {r['max_depth']}", "complexity": cfg.n_estimators[0] * r["max_depth"], "folds": r["folds"], "out_of_fold": r["error_n"]}
            for r in results if r["library"] == library and r["variant"] == "residual_magnitude"
        ]
        kept = choose(search, cfg)["label"]
        rule[library] = {"candidates": {r["label"]: r["folds"] for r in search}, "kept": kept}
        print(f"{library:12s} {cfg.select_rule} keeps {kept}", flush=True)
    # beyond the largest force it was shown: fitted below the split, asked above it
    lo, hi = y < args.split, y >= args.split
    beyond: dict[str, Any] = {"split_n": args.split, "fit_rows": int(lo.sum()), "test_rows": int(hi.sum())}
    b = baseline.copy().fit(X[lo], np.sqrt(y[lo]) if transform == "sqrt" else y[lo]).predict(X[hi])
    b = np.maximum(b, 0.0) ** 2 if transform == "sqrt" else b
    beyond["baseline_alone"] = relative(b, y[hi], min_n)
    for library in LIBRARIES:
        t = Regressor(library, first, seed=seed, n_threads=threads, transform=transform).fit(X[lo], y[lo]).predict(X[hi])
        beyond[library] = relative(t, y[hi], min_n)
    print(f"fitted below {args.split:g} N, asked above ({int(hi.sum())} rows): median / mean signed error, %: "
          + ", ".join(f"{k} {v['median_abs_pct']:.1f} / {v['mean_pct']:+.1f}" for k, v in beyond.items() if isinstance(v, dict)), flush=True)
    write_json_atomically(
        {"rows": int(len(y)), "folds": cfg.group_folds, "transform": transform, "force_min_n": min_n,
         "baseline": {"degree": cfg_on.force_baseline_degree, "alpha": cfg_on.baseline_alpha, "power": baseline.power},
         "baseline_alone": alone, "results": results, "select_rule": cfg.select_rule, "rule": rule, "beyond": beyond},
        args.out,
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
