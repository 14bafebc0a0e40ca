"""FBG features alone against FBG plus actuation inputs (align.features.actuation).

One fixed model (LightGBM, 100 trees, depth 5, learning rate 0.2, as in
analysis/feature_validation.py), so the comparison is about the inputs. On the
offline sessions only, never the unseen ones:

- grouped CV: leave one placement out, accuracy of P >= 0.5 against the
  vision labels, mean ± std over the folds;
- out-of-fold events: each row's probability from the fold that did not see
  its placement, the hysteresis chosen from those probabilities as train does
  (decision.choose_thresholds with params.yaml's model knobs), then per
  session the false alarms per minute of free motion, the missed contacts and
  the detection latency (median, p95), against the simulator's ground truth
  (gt_contact) and against the vision labels.

The actuation columns are computed by the pipeline's own code
(dataset.actuation.merge_actuation: the latest motor state at or before each
sample, within the spec's tolerance), from data/interim/motors.parquet. Every
variant is scored on the same rows (those with a motor state).

Usage (after ``dvc repro``; any pipeline data folder):
    python analysis/actuation_features.py [DATA_DIR] [--out PATH]
DATA_DIR holds processed/{offline.parquet,dataset.json} and interim/motors.parquet
(default data/). Writes reports/analysis/actuation_features.json and prints a table.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import lightgbm as lgb
import numpy as np
import pandas as pd
from sklearn.model_selection import LeaveOneGroupOut, cross_val_predict

from contactguard import paths
from contactguard.config import load_params
from contactguard.dataset.actuation import actuation_names, merge_actuation, motor_names_of
from contactguard.dataset.config import FeatureSpec
from contactguard.decision import apply_hysteresis, choose_thresholds
from contactguard.errors import DatasetError
from contactguard.evaluation.metrics import pool, stream_events
from contactguard.io import write_json_atomically

OUT = paths.REPORTS / "analysis" / "actuation_features.json"
PARAMS = {"n_estimators": 100, "max_depth": 5, "learning_rate": 0.2, "num_leaves": 31, "n_jobs": 2, "verbose": -1}
# the actuation inputs compared: as recorded, derived (the commanded bend and the
# tensions' balance), and the derived ones alone (how much the command alone tells)
VARIANTS = {
    "fbg": (True, ()),
    "fbg+position+tension": (True, ("position", "tension")),
    "fbg+bend+tension_balance": (True, ("bend", "tension_balance")),
    "bend+tension_balance_only": (False, ("bend", "tension_balance")),
}
EVENT_KEYS = ("false_alarms_per_min", "n_false_alarms", "n_missed", "n_events", "missed_share", "latency_median_ms", "latency_p95_ms", "free_motion_min")


def with_actuation(offline: pd.DataFrame, motors: pd.DataFrame, spec: FeatureSpec) -> tuple[pd.DataFrame, int]:
    """``offline``'s rows that have a motor state, with every actuation column; and how many were dropped."""
    names = motor_names_of(motors)
    by = dict(tuple(motors.groupby("session_id", sort=False)))
    parts = []
    dropped = 0
    for sid, rows in offline.groupby("session_id", sort=False):
        block, has = merge_actuation(rows["t_ns"].to_numpy(np.int64), by.get(sid), spec, names, str(sid))
        parts.append(pd.concat([rows[has].reset_index(drop=True), block], axis=1))
        dropped += int((~has).sum())
    return pd.concat(parts, ignore_index=True), dropped


def events(table: pd.DataFrame, p: np.ndarray, reference: str, thresholds: Any, cfg: Any) -> dict[str, float]:
    streams = []
    for _, idx in table.groupby("session_id", sort=True).indices.items():
        idx = idx[np.argsort(table["t_ns"].to_numpy()[idx], kind="stable")]
        t = table["t_ns"].to_numpy(np.int64)[idx]
        ref = table[reference].to_numpy()[idx]
        if (ref < 0).any():
            raise DatasetError(f"offline.parquet: session {table['session_id'].iloc[idx[0]]} has no ground truth (gt_contact -1); event figures against gt_contact need simulated sessions")
        streams.append(stream_events(ref, apply_hysteresis(p[idx], t, thresholds), t, cfg))
    out = pool(streams)
    return {k: round(float(out[k]), 4) for k in EVENT_KEYS if k in out}


def score(table: pd.DataFrame, columns: list[str], params: Any) -> dict[str, Any]:
    x = table[columns].to_numpy(np.float32)
    y = table["label"].to_numpy()
    groups = table["placement_id"].to_numpy()
    logo = LeaveOneGroupOut()
    p = cross_val_predict(lgb.LGBMClassifier(**PARAMS, random_state=0), x, y, cv=logo, groups=groups, method="predict_proba")[:, 1]
    correct = pd.Series((p >= 0.5) == y.astype(bool))
    by_fold = correct.groupby(groups).mean()
    m = params.model
    thresholds = choose_thresholds(y, p, gap=m.threshold_gap, prefer_on=m.threshold_prefer_on, j_tolerance=m.threshold_j_tolerance)
    return {
        "columns": columns,
        "grouped_mean": round(float(by_fold.mean()), 4),
        "grouped_std": round(float(by_fold.std(ddof=0)), 4),
        "grouped_by_fold": {str(k): round(float(v), 4) for k, v in by_fold.items()},
        "thresholds": {"on": thresholds.on, "off": thresholds.off, "min_hold_s": thresholds.min_hold_s},
        "events_vs_ground_truth": events(table, p, "gt_contact", thresholds, params.evaluate.events),
        "events_vs_vision_labels": events(table, p, "label", thresholds, params.evaluate.events),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data_dir", nargs="?", type=Path, default=Path("data"))
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    params = load_params()
    offline = pd.read_parquet(args.data_dir / "processed" / "offline.parquet")
    meta = json.loads((args.data_dir / "processed" / "dataset.json").read_text())
    motors = pd.read_parquet(args.data_dir / "interim" / "motors.parquet")
    fbg_cols = list(meta["feature_columns"])
    if (spec_in := meta.get("features", {})).get("actuation"):
        raise DatasetError(f"{args.data_dir}/processed/dataset.json: the dataset already has actuation inputs; run it on an FBG-only dataset")
    every = FeatureSpec(actuation=True, actuation_signals=("position", "tension", "bend", "tension_balance"))
    table, dropped = with_actuation(offline, motors, every)
    names = motor_names_of(motors)
    report: dict[str, Any] = {
        "data_dir": str(args.data_dir),
        "model": {"library": "lightgbm", **PARAMS},
        "fbg_features": spec_in,
        "actuation_tolerance_s": every.actuation_tolerance_s,
        "rows": len(table),
        "rows_dropped_without_motor_state": dropped,
        "placements": sorted(table["placement_id"].unique().tolist()),
        "variants": {},
    }
    for name, (with_fbg, signals) in VARIANTS.items():
        act = actuation_names(FeatureSpec(actuation=True, actuation_signals=signals), names) if signals else []
        report["variants"][name] = score(table, (fbg_cols if with_fbg else []) + act, params)
    write_json_atomically(report, args.out)
    print(f"{len(table)} offline rows ({dropped} without a motor state), leave-one-placement-out, LightGBM fixed")
    print(f"{'inputs':<28} {'grouped CV %':>14} {'FA/min':>7} {'missed':>9} {'p50 ms':>7} {'p95 ms':>7}   (events vs gt_contact)")
    for name, r in report["variants"].items():
        e = r["events_vs_ground_truth"]
        print(f"{name:<28} {100 * r['grouped_mean']:>7.1f} ± {100 * r['grouped_std']:<4.1f} {e.get('false_alarms_per_min', float('nan')):>7.2f} "
              f"{int(e['n_missed']):>4}/{int(e['n_events']):<4} {e.get('latency_median_ms', float('nan')):>7.0f} {e.get('latency_p95_ms', float('nan')):>7.0f}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
