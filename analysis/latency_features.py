"""Which inputs detect a contact soonest, out of fold, with the pipeline's own
model and threshold rule.

Offline sessions only (the unseen ones are never read). Unlike
analysis/temporal_features.py and analysis/actuation_features.py (one fixed
LightGBM, the ROC threshold rule), this scores each variant of the inputs
exactly as ``train`` scores the chosen configuration: the winner library's
tuned parameters (``reports/tune/<library>.json``), the out-of-fold
probabilities of ``training.fit.out_of_fold_proba`` (grouped by placement, as
``cv``), the thresholds of ``training.thresholds.choose`` (the events rule,
against the vision labels) and the out-of-fold event figures of
``evaluation.evaluate.out_of_fold_metrics`` (false alarms, misses, latency
against the simulator's ground truth, per kind of session).

The features of each variant are computed over every FBG sample of a session
by the pipeline's ``compute_stream`` (as ``align``), the actuation inputs by
``dataset.actuation.merge_actuation``, the cable residuals as
``align.features.actuation_signals: [cable_residual]`` computes them (the map
fitted on the offline free sweeps, ``analysis/location_residuals.py``);
every variant is scored on the same rows (those with a motor state).

Usage:
    nice -n 10 python analysis/latency_features.py [--library sklearn_hist] [--variants NAME ...] [--out JSON]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from contactguard import paths
from contactguard.config import load_params
from contactguard.dataset.actuation import actuation_names, bending_spec, fit_cable_model, merge_actuation, motor_names_of
from contactguard.dataset.config import FeatureSpec, TemporalSpec
from contactguard.dataset.features import feature_names
from contactguard.evaluation.evaluate import out_of_fold_metrics
from contactguard.io import read_json, write_json_atomically
from contactguard.learners.base import Knobs
from contactguard.training.fit import out_of_fold_proba
from contactguard.training.thresholds import choose
from contactguard.tuning.data import from_frame

sys.path.insert(0, str(Path(__file__).resolve().parent))
from location_residuals import ACTUATION, add_residuals, cable_inputs  # noqa: E402 (the cable model)
from temporal_features import features as stream_features  # noqa: E402 (the same recomputation)

# name -> (temporal lags in ms, actuation signals[, cable residuals])
VARIANTS: dict[str, tuple[tuple[int, ...], tuple[str, ...]] | tuple[tuple[int, ...], tuple[str, ...], bool]] = {
    "shape+d100/250ms (until 2026-12)": ((100, 250), ()),
    "shape+d20/50/100/250ms (default)": ((20, 50, 100, 250), ()),
    "shape+d50/100/250ms": ((50, 100, 250), ()),
    "shape+d30/100ms": ((30, 100), ()),
    "shape+d20/50ms": ((20, 50), ()),
    "default+bend,tension_balance": ((20, 50, 100, 250), ("bend", "tension_balance")),
    "default+position,tension": ((20, 50, 100, 250), ("position", "tension")),
    "shape+d10/20/50/100/250ms": ((10, 20, 50, 100, 250), ()),
    "shape+d10/50/100/250ms": ((10, 50, 100, 250), ()),
    "default+cable residuals": ((20, 50, 100, 250), (), True),
}
KEYS = ("false_alarms_per_min", "false_alarms_per_min_vision", "n_missed", "n_events", "latency_median_ms", "latency_p95_ms", "latency_p95_ms_ci95")


def cable_residuals(table: pd.DataFrame, fbg: pd.DataFrame, base: FeatureSpec, channels: list[str]) -> pd.DataFrame:
    """The bending the cables alone do not explain (analysis/location_residuals.py): the
    linear map from the motor state fitted on the offline free-sweep sessions."""
    bend = stream_features(table, fbg, bending_spec(base), channels).reset_index(drop=True)
    d = pd.concat([table[ACTUATION].reset_index(drop=True), bend], axis=1)
    free = (table["placement_id"].astype(str).str.startswith("free")).to_numpy()
    cols = list(bend.columns)
    add_residuals(d, cols, fit_cable_model(d.loc[free, cols].to_numpy(), cable_inputs(d[free])))
    return d.drop(columns=[*ACTUATION, *cols])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--library", default=None, help="default: the winner in reports/metrics.json (chosen by grouped CV)")
    ap.add_argument("--variants", nargs="*", default=None, help=f"a subset of: {'; '.join(VARIANTS)} (default: all)")
    ap.add_argument("--out", type=Path, default=None, help="default: reports/analysis/latency_features_<library>.json")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    params = load_params()
    lib = args.library or next(k for k, v in read_json(paths.REPORTS / "metrics.json").items() if isinstance(v, dict) and v.get("winner"))
    knobs = Knobs.from_dict(read_json(paths.TUNE_REPORTS / f"{lib}.json")["chosen"]["params"])
    offline = pd.read_parquet(paths.OFFLINE)
    meta = json.loads(paths.DATASET_JSON.read_text())
    channels = list(meta["channel_names"])
    fbg = pd.read_parquet(paths.FBG, columns=["session_id", "t_ns", *channels])
    motors = pd.read_parquet(paths.MOTORS)
    names = motor_names_of(motors)
    every = FeatureSpec(actuation=True, actuation_signals=("position", "tension", "bend", "tension_balance"))
    by = dict(tuple(motors.groupby("session_id", sort=False)))
    parts = []
    for sid, rows in offline.groupby("session_id", sort=False):
        block, has = merge_actuation(rows["t_ns"].to_numpy(np.int64), by.get(sid), every, names, str(sid))
        parts.append(pd.concat([rows[has].reset_index(drop=True), block], axis=1))
    table = pd.concat(parts, ignore_index=True)
    base = FeatureSpec.model_validate(meta["features"])
    report: dict[str, Any] = {"library": lib, "params": knobs.to_dict(), "rows": len(table), "rows_without_motor_state": len(offline) - len(table), "variants": {}}
    print(f"{lib} {knobs.to_dict()}: {len(table)} offline rows ({len(offline) - len(table)} without a motor state)")
    unknown = sorted(set(args.variants or ()) - set(VARIANTS))
    if unknown:
        raise SystemExit(f"latency_features: unknown variants {unknown}; choose from: {'; '.join(VARIANTS)}")
    residuals: pd.DataFrame | None = None
    for name, (lags, signals, *cable) in VARIANTS.items():
        if args.variants and name not in args.variants:
            continue
        spec = base.model_copy(update={"temporal": TemporalSpec(lags_ms=lags, of="shape"), "actuation": False})
        cols = feature_names(spec, channels)
        x = stream_features(table, fbg, spec, channels)
        act = actuation_names(FeatureSpec(actuation=True, actuation_signals=signals), names) if signals else []
        frame = pd.concat([x.reset_index(drop=True), table.drop(columns=[c for c in cols if c in table]).reset_index(drop=True)], axis=1)
        if cable and cable[0]:
            if residuals is None:
                residuals = cable_residuals(table, fbg, base, channels)
            act = list(residuals.columns)
            frame = pd.concat([frame, residuals], axis=1)
        data = from_frame(frame, meta | {"feature_columns": cols + act}, "offline")
        p = out_of_fold_proba(lib, knobs, data, params)
        th = choose(params.model, params.evaluate.events, data.y, p, data.sessions, data.t_ns, data.groups)
        m = out_of_fold_metrics(data.sessions, data.t_ns, data.y, p, th, params.evaluate, data.gt_contact, data.groups)
        assert m is not None
        grouped = pd.Series((p >= 0.5) == data.y.astype(bool)).groupby(data.groups).mean()
        row = {
            "features": len(cols) + len(act),
            "thresholds": th.to_dict(),
            "grouped_accuracy_mean": round(float(grouped.mean()), 4),
            "grouped_accuracy_std": round(float(grouped.std(ddof=0)), 4),
            **{k: m.get(k) for k in KEYS},
            "by_kind": {k: {kk: v.get(kk) for kk in KEYS} for k, v in m.get("by_kind", {}).items()},
        }
        report["variants"][name] = row
        print(
            f"{name:<32} acc {100 * row['grouped_accuracy_mean']:5.2f} ± {100 * row['grouped_accuracy_std']:4.2f}  on {th.on:.2f}  "
            f"FA/min {row['false_alarms_per_min']:.2f} (vision {row['false_alarms_per_min_vision']:.2f})  missed {row['n_missed']:.0f}/{row['n_events']:.0f}  "
            f"latency {row['latency_median_ms']:.0f} / p95 {row['latency_p95_ms']:.0f} ms {row['latency_p95_ms_ci95']}",
            flush=True,
        )
    report["seconds"] = round(time.perf_counter() - t0, 1)
    out = args.out or paths.REPORTS / "analysis" / f"latency_features_{lib}.json"
    write_json_atomically(report, out)
    print(f"wrote {out} ({report['seconds']} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
