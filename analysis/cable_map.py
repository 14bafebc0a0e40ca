"""Which map of the cables' state the cable residuals are taken against
(``align.features.cable_map``), out of fold on the offline sessions only.

The cable residuals are each node's bending less what the cables alone bend
it by, by a map fitted on the offline free sweeps (``dataset.actuation``).
Whatever that map leaves in free motion is noise to the location and force
regressors: a graze of 0.1 N adds 30-160 ppm, and the linear map leaves 13-22
ppm. Each candidate adds terms to the linear map ``[1, T_1 - T_2, T_1 + T_2,
u_1 - u_2]`` (T in N, u in mm here) and is scored two ways:

- ``held_out_free_rms_ppm``: fitted on one free-sweep session, the rms of what
  it leaves of the other's bending (x components per node, both ways);
- ``location`` and ``force``: the residuals recomputed with that map (fitted
  on both free sweeps, as align does), the train stage's baseline alone
  (``learners.baseline``: the location's cubic of the profile, weighted and
  clipped to the labels' span; the force's magnitude baseline on its square
  root), out of fold by the train stage's own GroupKFold over placements on
  its own seeded 4000 contact rows: mean |error| against the vision label
  and per fold (what the search selects by), median and p90 against the
  simulator's truth, and the location's median below 0.2 N.

A term that mixes two inputs (``quadratic``, ``stroke_and_tension_cubic``,
``stroke_cubic_tension_product``) fits the free sweeps best and the contacts
worst: in free motion the tensions and strokes move together along one
curve, so such a term is not pinned down off it, which is where a contact
takes them. ``tension_cubic`` (the default) is the one extra term that is
lower than the linear map in every fold for the location. Offline sessions
only.

Usage (after ``dvc repro``; about a minute on two cores):
    python analysis/cable_map.py [--out reports/analysis/cable_map.json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from contactguard import paths
from contactguard.config import load_params
from contactguard.dataset.config import FeatureSpec
from contactguard.io import write_json_atomically
from contactguard.learners.base import Knobs
from contactguard.learners.baseline import ProfileBaseline, residual_columns
from contactguard.learners.regressor import Regressor
from contactguard.training.regression import error_stats, fold_of
from contactguard.tuning.data import sample_rows

sys.path.insert(0, str(Path(__file__).resolve().parent))
from location_residuals import with_bending_and_motors  # noqa: E402 (the bending and motor state per sample, as align)

#: each candidate's terms beyond the linear map, from td = T_1 - T_2, ts = T_1 + T_2 (N), ud = u_1 - u_2 (mm)
CANDIDATES = {
    "linear": lambda td, ts, ud: [],
    "tension_cubic": lambda td, ts, ud: [td**3],
    "stroke_cubic": lambda td, ts, ud: [ud**3],
    "stroke_cubic_quintic": lambda td, ts, ud: [ud**3, ud**5],
    "tension_square_cube": lambda td, ts, ud: [td**2, td**3],
    "tension_square_product": lambda td, ts, ud: [td**2, td * ts],
    "stroke_square": lambda td, ts, ud: [ud**2],
    "stroke_square_cube": lambda td, ts, ud: [ud**2, ud**3],
    "absolute": lambda td, ts, ud: [np.abs(td), np.abs(ud)],
    "quadratic": lambda td, ts, ud: [td**2, td * ud, ud**2, ts * td, ts * ud],
    "stroke_and_tension_cubic": lambda td, ts, ud: [td**3, ud**3],
    "stroke_cubic_tension_product": lambda td, ts, ud: [ud**3, td * ts],
}


def design(d: pd.DataFrame, name: str) -> np.ndarray:
    td = (d["tension_left_n"] - d["tension_right_n"]).to_numpy(np.float64)
    ts = (d["tension_left_n"] + d["tension_right_n"]).to_numpy(np.float64)
    ud = (d["position_left_m"] - d["position_right_m"]).to_numpy(np.float64) * 1e3
    return np.column_stack([np.ones(len(d)), td, ts, ud, *CANDIDATES[name](td, ts, ud)])


def fit(d: pd.DataFrame, bend: list[str], name: str) -> np.ndarray:
    coef, *_ = np.linalg.lstsq(design(d, name), d[bend].to_numpy(np.float64), rcond=None)
    return coef


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=paths.REPORTS / "analysis" / "cable_map.json")
    args = ap.parse_args(argv)
    params = load_params()
    cfg, seed = params.model.regression, params.seed
    meta = json.loads(paths.DATASET_JSON.read_text())
    channels = list(meta["channel_names"])
    columns = list(meta["feature_columns"]) + list(meta.get("regressor_columns") or [])
    at = residual_columns(columns)
    if at is None:
        raise SystemExit("cable_map: the dataset has no cable residual columns; run with align.features.actuation_signals=[cable_residual]")
    fbg = pd.read_parquet(paths.FBG, columns=["session_id", "t_ns", *channels])
    spec = FeatureSpec.model_validate({**meta["features"], "bending": True, "shape": False, "temporal": {"lags_ms": []}})
    offline = with_bending_and_motors(pd.read_parquet(paths.OFFLINE), fbg, pd.read_parquet(paths.MOTORS), spec, channels)
    bend = [c for c in offline.columns if c.endswith("_ppm") and "_bend_" in c]
    placement = offline["placement_id"].astype(str)
    free = offline[placement.str.startswith("free")]
    sweeps = [free[free["placement_id"] == p] for p in sorted(free["placement_id"].unique())]
    contact = offline[(offline["label"] == 1) & offline["label_s_mm"].notna()].reset_index(drop=True)
    rows = contact.iloc[sample_rows(len(contact), cfg.max_rows, seed)].reset_index(drop=True)
    fold = fold_of(rows["placement_id"].astype(str).to_numpy(), cfg)
    label, truth, force = rows["label_s_mm"].to_numpy(), rows["gt_s_mm"].to_numpy(), rows["gt_force_n"].to_numpy()
    knobs = Knobs(n_estimators=cfg.n_estimators[0], max_depth=cfg.max_depth[0], learning_rate=cfg.learning_rate[0])
    report: dict[str, Any] = {
        "free_sweeps": [str(s["session_id"].iloc[0]) for s in sweeps], "rows": int(len(rows)), "folds": cfg.group_folds, "candidates": {},
    }
    for name in CANDIDATES:
        held = []
        for a, b in ((0, 1), (1, 0))[: len(sweeps) * (len(sweeps) - 1)]:
            left = sweeps[b][bend].to_numpy() - design(sweeps[b], name) @ fit(sweeps[a], bend, name)
            held.append(np.sqrt((left**2).mean(axis=0))[0::2].round(1).tolist())
        X = rows[columns].to_numpy(np.float64).copy()
        X[:, at] = rows[bend].to_numpy() - design(rows, name) @ fit(free, bend, name)
        X = X.astype(np.float32)
        entry: dict[str, Any] = {"held_out_free_rms_ppm": held}
        for target, y, kw in (
            ("location", label, {"baseline": ProfileBaseline(at, cfg.baseline_degree, cfg.baseline_alpha, weight=cfg.baseline_weight), "clip": True}),
            ("force", force, {"baseline": ProfileBaseline(at, cfg.force_baseline_degree, cfg.baseline_alpha, power=0.5), "transform": "sqrt"}),
        ):
            pred = np.full(len(y), np.nan)
            for k in range(int(fold.max()) + 1):
                tr, te = fold != k, fold == k
                pred[te] = Regressor("sklearn_gbm", knobs, seed=seed, trees=False, **kw).fit(X[tr], y[tr]).predict(X[te])
            ref = truth if target == "location" else y
            ok = np.isfinite(ref)
            out = {
                "vision" if target == "location" else "force": error_stats(pred - y),
                "folds": [error_stats(pred[fold == k] - y[fold == k])["mean_abs"] for k in range(int(fold.max()) + 1)],
            }
            if target == "location":
                out["truth"] = error_stats(pred[ok] - ref[ok])
                graze = ok & (force < params.evaluate.location.force_min_n)
                out["truth_below_force_min"] = error_stats(pred[graze] - ref[graze])
            else:
                firm = y > params.evaluate.location.force_min_n
                out["median_relative_pct_above_force_min"] = float(np.median(np.abs(pred[firm] / y[firm] - 1)) * 100)
            entry[target] = out
        report["candidates"][name] = entry
        loc, frc = entry["location"], entry["force"]
        print(
            f"{name:30s} held-out free rms {held} ppm | location mean {loc['vision']['mean_abs']:.3f} mm, folds "
            f"{np.round(loc['folds'], 3).tolist()}, truth median {loc['truth']['median_abs']:.3f} p90 {loc['truth']['p90_abs']:.2f}, "
            f"below {params.evaluate.location.force_min_n:g} N {loc['truth_below_force_min']['median_abs']:.2f} | force mean "
            f"{frc['force']['mean_abs']:.3f} N, folds {np.round(frc['folds'], 3).tolist()}, {frc['median_relative_pct_above_force_min']:.1f} %",
            flush=True,
        )
    write_json_atomically(report, args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
