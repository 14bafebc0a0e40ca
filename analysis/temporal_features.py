"""Per-sample features against per-sample + temporal features (dataset.temporal),
on the offline sessions only, grouped by placement.

One fixed model (LightGBM, 100 trees, depth 5, learning rate 0.2, as
analysis/feature_validation.py), so the comparison is about the features. For
each variant: leave-one-placement-out accuracy against the vision labels, and
the out-of-fold probabilities through the hysteresis, per session in time
order, giving the event figures (false alarms per minute of free motion,
missed events, detection latency median and p95) against the simulator's
ground truth ``gt_contact`` and against the vision labels. Two threshold
choices: fixed (on 0.6, off 0.4, min_hold 0.25 s: the runner's defaults) and
the train rule (``decision.choose_thresholds`` on the pooled out-of-fold
probabilities, as ``stages/train.py`` does). The unseen sessions are never read.

The temporal features are recomputed as ``align`` computes them: over every
FBG sample of a session (data/interim/fbg.parquet), with the spec of
dataset.json (its fitted reference wavelength) plus ``temporal``, then taken
at the labelled rows; the per-sample columns are checked against the table's.

Usage (re-runnable on any offline table, e.g. after a new session lands):
    nice -n 10 python analysis/temporal_features.py [OFFLINE_PARQUET] [--fbg FBG_PARQUET] [--out JSON]
Defaults: data/processed/offline.parquet, data/interim/fbg.parquet beside it
(../interim), dataset.json beside it, reports/analysis/temporal_features.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import lightgbm as lgb
import numpy as np
import pandas as pd
from sklearn.model_selection import LeaveOneGroupOut

from contactguard import paths
from contactguard.dataset.config import FeatureSpec, TemporalSpec
from contactguard.dataset.features import compute_stream, feature_names, sample_feature_names
from contactguard.decision import Thresholds, apply_hysteresis, choose_thresholds
from contactguard.errors import DatasetError
from contactguard.evaluation.config import EventsConfig
from contactguard.evaluation.metrics import pool, stream_events
from contactguard.io import write_json_atomically

PARAMS = {"n_estimators": 100, "max_depth": 5, "learning_rate": 0.2, "num_leaves": 31, "n_jobs": 2, "verbose": -1}
FIXED = Thresholds(on=0.6, off=0.4, min_hold_s=0.25)
# name -> temporal spec (None: per-sample only)
VARIANTS: dict[str, TemporalSpec | None] = {
    "per_sample": None,
    "shape+d20/50/100ms": TemporalSpec(lags_ms=(20, 50, 100), of="shape"),
    "shape+d50/100/200ms": TemporalSpec(lags_ms=(50, 100, 200), of="shape"),
    "shape+d100/250ms": TemporalSpec(lags_ms=(100, 250), of="shape"),
}


def features(offline: pd.DataFrame, fbg: pd.DataFrame, spec: FeatureSpec, channels: list[str]) -> pd.DataFrame:
    """The feature columns of ``spec`` at the offline rows, computed per session over every FBG sample."""
    names = feature_names(spec, channels)
    parts = []
    for sid, s in fbg[fbg["session_id"].isin(offline["session_id"].unique())].groupby("session_id", sort=False):
        s = s.sort_values("t_ns", kind="stable")
        f = compute_stream(s["t_ns"].to_numpy(np.int64), s[channels].to_numpy(np.float64), spec, channels)
        parts.append(pd.DataFrame(f, columns=names).assign(session_id=sid, t_ns=s["t_ns"].to_numpy(np.int64)))
    table = offline[["session_id", "t_ns"]].merge(pd.concat(parts), on=["session_id", "t_ns"], how="left", validate="one_to_one")
    if table[names[0]].isna().all():
        raise DatasetError("temporal_features: no offline row found in the FBG table; give the fbg.parquet of the same pipeline run (--fbg)")
    return table[names]


def events(table: pd.DataFrame, p: np.ndarray, thresholds: Thresholds, truth: str) -> dict[str, float]:
    streams = []
    for _, rows in table.assign(_p=p).groupby("session_id", sort=True):
        rows = rows.sort_values("t_ns", kind="stable")
        y = rows[truth].to_numpy(np.int8)
        t = rows["t_ns"].to_numpy(np.int64)
        d = apply_hysteresis(rows["_p"].to_numpy(np.float64), t, thresholds)
        keep = y >= 0
        streams.append(stream_events(y[keep], d[keep], t[keep], EventsConfig()))
    return {k: round(v, 4) for k, v in pool(streams).items()}


def evaluate(x: np.ndarray, table: pd.DataFrame) -> dict[str, Any]:
    y = table["label"].to_numpy(np.int8)
    groups = table["placement_id"].to_numpy()
    p = np.full(len(y), np.nan)
    by_fold = {}
    for tr, te in LeaveOneGroupOut().split(x, y, groups):
        model = lgb.LGBMClassifier(**PARAMS, random_state=0).fit(x[tr], y[tr])
        p[te] = model.predict_proba(x[te])[:, 1]
        by_fold[str(groups[te][0])] = round(float(np.mean((p[te] >= 0.5) == y[te])), 4)
    acc = np.array(list(by_fold.values()))
    chosen = choose_thresholds(y, p, gap=0.2, min_hold_s=0.25, prefer_on=0.6, j_tolerance=0.01)
    return {
        "grouped_accuracy_mean": round(float(acc.mean()), 4),
        "grouped_accuracy_std": round(float(acc.std()), 4),
        "grouped_accuracy_pooled": round(float(np.mean((p >= 0.5) == y)), 4),
        "grouped_by_fold": by_fold,
        "fixed_thresholds": FIXED.to_dict(),
        "events_fixed_vs_ground_truth": events(table, p, FIXED, "gt_contact"),
        "events_fixed_vs_vision": events(table, p, FIXED, "label"),
        "train_rule_thresholds": chosen.to_dict(),
        "events_train_rule_vs_ground_truth": events(table, p, chosen, "gt_contact"),
        "events_train_rule_vs_vision": events(table, p, chosen, "label"),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("offline", nargs="?", type=Path, default=paths.PROCESSED / "offline.parquet")
    ap.add_argument("--fbg", type=Path, default=None, help="default: ../interim/fbg.parquet beside the offline table")
    ap.add_argument("--dataset-json", type=Path, default=None, help="default: dataset.json beside the offline table")
    ap.add_argument("--out", type=Path, default=paths.REPORTS / "analysis" / "temporal_features.json")
    args = ap.parse_args(argv)
    fbg_path = args.fbg or args.offline.parent.parent / "interim" / "fbg.parquet"
    meta_path = args.dataset_json or args.offline.parent / "dataset.json"
    for p in (args.offline, fbg_path, meta_path):
        if not p.exists():
            raise SystemExit(f"temporal_features: {p} does not exist; run the pipeline (dvc repro) or give the path")
    t0 = time.process_time()
    offline = pd.read_parquet(args.offline)
    if "role" in offline and (offline["role"] != "offline").any():
        raise SystemExit(f"temporal_features: {args.offline} holds non-offline rows; give the offline table only")
    meta = json.loads(meta_path.read_text())
    channels = list(meta["channel_names"])
    fbg = pd.read_parquet(fbg_path, columns=["session_id", "t_ns", *channels])
    base = FeatureSpec.model_validate({k: v for k, v in meta["features"].items() if k != "temporal"})
    per_sample = sample_feature_names(base, channels)
    report: dict[str, Any] = {
        "offline": str(args.offline),
        "rows": len(offline),
        "sessions": sorted(offline["session_id"].unique().tolist()),
        "placements": sorted(offline["placement_id"].unique().tolist()),
        "model": {"library": "lightgbm", **PARAMS},
        "cv": "leave one placement out (placement_id), trained on the vision label",
        "base_spec": base.model_dump(mode="json", exclude={"reference_wavelength_nm"}),
        "variants": {},
    }
    for name, temporal in VARIANTS.items():
        spec = base if temporal is None else base.model_copy(update={"temporal": temporal})
        x = features(offline, fbg, spec, channels)
        check = float(np.nanmax(np.abs(x[per_sample].to_numpy() - offline[per_sample].to_numpy())))
        if not check <= 1e-9:
            raise SystemExit(f"temporal_features: the recomputed per-sample features differ from {args.offline}'s by {check:g}; give the fbg.parquet and dataset.json of the same run")
        entry = evaluate(x.to_numpy(np.float64), offline)
        report["variants"][name] = {"temporal": None if temporal is None else temporal.model_dump(mode="json"), "n_features": x.shape[1], **entry}
        ev = entry["events_fixed_vs_ground_truth"]
        print(
            f"{name:<22} grouped acc {100 * entry['grouped_accuracy_mean']:5.1f} ± {100 * entry['grouped_accuracy_std']:4.1f}  "
            f"FA/min {ev.get('false_alarms_per_min', float('nan')):5.2f}  missed {ev['n_missed']:.0f}/{ev['n_events']:.0f}  "
            f"latency {ev.get('latency_median_ms', float('nan')):6.1f} / p95 {ev.get('latency_p95_ms', float('nan')):6.1f} ms",
            flush=True,
        )
    report["cpu_s"] = round(time.process_time() - t0, 1)
    write_json_atomically(report, args.out)
    print(f"wrote {args.out} ({report['cpu_s']} s CPU)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
