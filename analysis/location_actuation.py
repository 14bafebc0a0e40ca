"""What the sensor cannot tell about where, and what the actuation adds (issue 13, item 5).

On the offline sessions only (never the unseen ones), the location regressor
of the train stage (``training.regression.out_of_fold``: LightGBM, the first
configuration of ``model.regression``'s grid, GroupKFold over placements)
with three sets of inputs, on the same contact rows:

- ``fbg``: the dataset's FBG features (what is shipped);
- ``fbg+position+tension``: plus the recorded motor positions and cable tensions;
- ``fbg+bend+tension_balance``: plus the commanded bend and the tensions' balance.

Each is scored out of fold against the vision label it learns (``label_s_mm``)
and against the simulator's truth (``gt_s_mm``): median and p90 of |error|
(mm), and the error by true arc length in 2.5 mm bins. Three nodes see
curvature at three places; a contact beyond the last node bends every node by
the same moment as a cable tension would, so location and cable moment trade
off there: the tension inputs are what could tell them apart.

Usage (after ``dvc repro``): ``nice -n 10 python analysis/location_actuation.py [DATA_DIR] [--out PATH]``
(default data/; writes reports/analysis/location_actuation.json and prints a table).
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from contactguard import paths
from contactguard.config import load_params
from contactguard.dataset.config import FeatureSpec
from contactguard.io import write_json_atomically
from contactguard.learners.base import Knobs
from contactguard.training.regression import error_stats, out_of_fold

OUT = paths.REPORTS / "analysis" / "location_actuation.json"
VARIANTS = {
    "fbg": (),
    "fbg+position+tension": ("position", "tension"),
    "fbg+bend+tension_balance": ("bend", "tension_balance"),
}


def _with_actuation() -> Any:
    spec = importlib.util.spec_from_file_location("actuation_features", Path(__file__).with_name("actuation_features.py"))
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.with_actuation


def by_arc_length(err: np.ndarray, s_true: np.ndarray, bin_mm: float = 2.5) -> dict[str, Any]:
    out = {}
    for lo in np.arange(0.0, 35.0, bin_mm):
        m = (s_true >= lo) & (s_true < lo + bin_mm) | ((lo + bin_mm >= 35.0) & (s_true >= lo))
        if m.sum() >= 20:
            out[f"{lo:g}-{lo + bin_mm:g}mm"] = error_stats(err[m])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="?", type=Path, default=Path("data"))
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    params = load_params()
    cfg = params.model.regression
    offline = pd.read_parquet(args.data / "processed" / "offline.parquet")
    spec_json = json.loads((args.data / "processed" / "dataset.json").read_text())
    motors = pd.read_parquet(args.data / "interim" / "motors.parquet")
    fbg_cols = list(spec_json["feature_columns"])
    knobs = Knobs(n_estimators=cfg.n_estimators[0], max_depth=cfg.max_depth[-1], learning_rate=cfg.learning_rate[0])
    with_actuation = _with_actuation()
    tables: dict[str, tuple[pd.DataFrame, list[str]]] = {}
    for name, signals in VARIANTS.items():
        if not signals:
            continue
        spec = FeatureSpec(actuation=True, actuation_signals=list(signals))
        table, _ = with_actuation(offline, motors, spec)
        extra = [c for c in table.columns if c not in offline.columns]
        tables[name] = (table, fbg_cols + extra)
    # the same rows for every variant: those with a motor state
    common = offline if not tables else next(iter(tables.values()))[0]
    keys = set(zip(common["session_id"], common["t_ns"]))
    tables["fbg"] = (offline[[k in keys for k in zip(offline["session_id"], offline["t_ns"])]].reset_index(drop=True), fbg_cols)
    result: dict[str, Any] = {"model": f"lightgbm {knobs.label()}", "folds": f"GroupKFold({cfg.group_folds}) over placements", "variants": {}}
    for name in VARIANTS:
        table, cols = tables[name]
        contact = table[(table["label"] == 1) & table["label_s_mm"].notna()].reset_index(drop=True)
        rows = np.sort(np.random.default_rng(params.seed).choice(len(contact), min(len(contact), cfg.max_rows or len(contact)), replace=False))
        contact = contact.iloc[rows].reset_index(drop=True)
        X = contact[cols].to_numpy(np.float32)
        pred = out_of_fold("lightgbm", knobs, X, contact["label_s_mm"].to_numpy(), contact["placement_id"].astype(str).to_numpy(), cfg, params.seed, params.model.n_threads)
        s_true = contact["gt_s_mm"].to_numpy()
        ok = np.isfinite(s_true)
        result["variants"][name] = {
            "inputs": len(cols),
            "rows": int(len(contact)),
            "vs_vision": error_stats(pred - contact["label_s_mm"].to_numpy()),
            "vs_ground_truth": error_stats(pred[ok] - s_true[ok]),
            "by_true_arc_length": by_arc_length(pred[ok] - s_true[ok], s_true[ok]),
        }
    write_json_atomically(result, args.out)
    print(f"{'variant':28s} {'vs vision med/p90 (mm)':>24s} {'vs truth med/p90 (mm)':>24s}")
    for name, r in result["variants"].items():
        v, g = r["vs_vision"], r["vs_ground_truth"]
        print(f"{name:28s} {v['median_abs']:>11.2f} {v['p90_abs']:>11.2f}  {g['median_abs']:>11.2f} {g['p90_abs']:>11.2f}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
