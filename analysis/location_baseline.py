"""The location regressor with and without its profile baseline, out of fold on
the offline contact samples, for every library and depth of the grid.

The train stage's own search (``training.regression``): the offline samples the
camera labels a contact, the vision label's arc length as the target, a seeded
subset of at most ``model.regression.max_rows``, GroupKFold(``group_folds``)
over placements, the grid's ``n_estimators`` and ``learning_rate``. Each fold's
regressor is the trees alone (``none``), or the trees correcting the
ridge-fitted polynomial of the cable residuals' profile
(``residual_profile``, ``learners.baseline``), or the trees given that profile
as three more inputs (``profile_as_inputs``: what does not work, for the
record). Also the baseline alone for degrees 1-3, three ridge strengths and
both row weights (``baseline_weight``; where the default's degree, alpha and
weight come from), and per library what
``select_rule`` keeps of the baseline alone and the trees on it (``rule``:
each candidate's per-fold mean |error| and the choice, by the rule alone: the
train stage also applies ``transfer_check`` and clips the location to its
labels' span, ``location_clip``, which this script does not; what train
kept is in metadata.json, docs/training.md). Errors against the vision
labels (what the search reads, mm) and against the simulator's truth. And
what the profile can tell (``profile_by_arc_length``): per 2.5 mm of the
vision label's arc length, the median profile and its spread (median
absolute deviation per node), and how far the next bin's median lies in
units of that spread; where it is under 1 the profile hardly tells the two
apart. Offline sessions only.

Usage (after ``dvc repro``; about a minute and a half on two cores):
    python analysis/location_baseline.py [--out reports/analysis/location_baseline.json]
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
from contactguard.learners.baseline import WEIGHTS, ProfileBaseline, along_profile, residual_columns
from contactguard.training.regression import choose, error_stats, fold_of, out_of_fold, target_rows
from contactguard.tuning.data import load_offline, sample_rows

LIBRARIES = ("sklearn_gbm", "sklearn_hist", "xgboost", "lightgbm")


def profile_by_arc_length(profile: np.ndarray, s_mm: np.ndarray, bin_mm: float = 2.5, min_rows: int = 20) -> list[dict[str, Any]]:
    """Per ``bin_mm`` of ``s_mm`` with at least ``min_rows`` rows: the median
    profile, its spread (the median absolute deviation per node) and the
    distance to the next such bin's median over the mean of their spreads' norms."""
    rows: list[dict[str, Any]] = []
    for lo in np.arange(np.floor(s_mm.min() / bin_mm) * bin_mm, s_mm.max() + 1e-9, bin_mm):
        inside = (s_mm >= lo) & (s_mm < lo + bin_mm)
        if inside.sum() < min_rows:
            continue
        med = np.median(profile[inside], axis=0)
        mad = np.median(np.abs(profile[inside] - med), axis=0)
        rows.append({"s_lo_mm": float(lo), "s_hi_mm": float(lo + bin_mm), "n": int(inside.sum()),
                     "median": np.round(med, 3).tolist(), "spread": np.round(mad, 3).tolist()})
    for a, b in zip(rows, rows[1:], strict=False):
        gap = float(np.linalg.norm(np.subtract(b["median"], a["median"])))
        a["to_next_in_spreads"] = round(gap / max(0.5 * (np.linalg.norm(a["spread"]) + np.linalg.norm(b["spread"])), 1e-9), 2)
    if rows:
        rows[-1]["to_next_in_spreads"] = None
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=paths.REPORTS / "analysis" / "location_baseline.json")
    args = ap.parse_args(argv)
    params = load_params()
    cfg, seed, threads = params.model.regression, params.seed, params.model.n_threads
    data = load_offline(paths.OFFLINE)
    columns = data.feature_columns + data.regressor_columns
    at = residual_columns(columns)
    if at is None:
        raise SystemExit("location_baseline: the dataset has no cable residual columns; run with align.features.actuation_signals=[cable_residual]")
    rows = target_rows(data, "label_s_mm")
    X, y, groups = data.X_targets[rows], data.targets["label_s_mm"][rows], data.groups[rows]  # type: ignore[index]
    truth = data.targets.get("gt_s_mm")  # type: ignore[union-attr]
    gt = truth[rows] if truth is not None else None
    sub = sample_rows(len(y), cfg.max_rows, seed)
    X, y, groups = X[sub], y[sub], groups[sub]
    gt = gt[sub] if gt is not None else None

    fold = fold_of(groups, cfg)

    def stats(pred: np.ndarray) -> dict[str, Any]:
        out: dict[str, Any] = {"vision": error_stats(pred - y)}
        out["folds"] = [error_stats(pred[fold == k] - y[fold == k])[cfg.select_by] for k in range(int(fold.max()) + 1)]
        if gt is not None and np.isfinite(gt).any():
            ok = np.isfinite(gt)
            out["truth"] = error_stats(pred[ok] - gt[ok])
        return out

    profile = profile_by_arc_length(along_profile(X[:, at]), y)
    for row in profile:
        print(f"profile at {row['s_lo_mm']:g}-{row['s_hi_mm']:g} mm ({row['n']} rows): median {row['median']}, spread {row['spread']}, "
              f"next bin {row['to_next_in_spreads']} spreads away", flush=True)
    results: list[dict[str, Any]] = []
    alone: list[dict[str, Any]] = []
    for weight in WEIGHTS:
        for degree in (1, 2, 3):
            for alpha in (0.1, 1.0, 10.0):
                pred = np.full(len(y), np.nan)
                for k in range(int(fold.max()) + 1):  # the folds out_of_fold uses
                    tr, te = fold != k, fold == k
                    pred[te] = ProfileBaseline(at, degree, alpha, weight=weight).fit(X[tr], y[tr]).predict(X[te])
                row = {"weight": weight, "degree": degree, "alpha": alpha, **stats(pred)}
                if (weight, degree, alpha) == (cfg.baseline_weight, cfg.baseline_degree, cfg.baseline_alpha):
                    default_alone = row
                alone.append(row)
                print(f"baseline alone, weight {weight}, degree {degree}, alpha {alpha:g}: median {row['vision']['median_abs']:.2f} mm, "
                      f"mean {row['vision']['mean_abs']:.2f}, folds {np.round(row['folds'], 2).tolist()}", flush=True)
    with_profile = np.column_stack([X, along_profile(X[:, at])]).astype(np.float32)
    for library in LIBRARIES:
        for depth in cfg.max_depth:
            knobs = Knobs(n_estimators=cfg.n_estimators[0], max_depth=depth, learning_rate=cfg.learning_rate[0])
            for variant in ("none", "residual_profile", "profile_as_inputs"):
                if variant == "profile_as_inputs":
                    pred = out_of_fold(library, knobs, with_profile, y, groups, cfg, seed, threads)
                else:
                    baseline = ProfileBaseline(at, cfg.baseline_degree, cfg.baseline_alpha, weight=cfg.baseline_weight) if variant == "residual_profile" else None
                    pred = out_of_fold(library, knobs, X, y, groups, cfg, seed, threads, baseline=baseline)
                row = {"library": library, "max_depth": depth, "variant": variant, **stats(pred)}
                results.append(row)
                v = row["vision"]
                print(f"{library:12s} depth {depth} {variant:17s}: mean {v['mean_abs']:.2f} mm, median {v['median_abs']:.2f}, p90 {v['p90_abs']:.2f}", flush=True)
    rule: dict[str, Any] = {}
    for library in LIBRARIES:
        search = [{"label": "the baseline alone", "complexity": 0, "folds": default_alone["folds"], "out_of_fold": default_alone["vision"]}]
        search += [
            {"label": f"depth {r['max_depth']}", "complexity": cfg.n_estimators[0] * r["max_depth"], "folds": r["folds"], "out_of_fold": r["vision"]}
            for r in results if r["library"] == library and r["variant"] == "residual_profile"
        ]
        kept = choose(search, cfg)["label"]
        rule[library] = {"candidates": {r["label"]: r["folds"] for r in search}, "kept": kept}
        print(f"{library:12s} {cfg.select_rule} keeps {kept} (per-fold {cfg.select_by}: {rule[library]['candidates']})", flush=True)
    write_json_atomically(
        {"rows": int(len(y)), "folds": cfg.group_folds, "baseline": {"degree": cfg.baseline_degree, "alpha": cfg.baseline_alpha, "weight": cfg.baseline_weight},
         "baseline_alone": alone, "results": results, "select_rule": cfg.select_rule, "rule": rule,
         "profile_by_arc_length": profile},
        args.out,
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
