"""Shuffled k-fold against leave-one-placement-out, for the paper's raw
wavelengths and for the default scale-free bending profile.

One fixed model (LightGBM, 100 trees, depth 5, learning rate 0.2), so the
comparison is about the features and the validation, not the tuning. The
labels are the vision labels of the offline sessions (data/processed); the
raw wavelengths are the FBG samples of data/interim at the same times. Run on
all offline sessions and on the paper's protocol (the five placements, the
stylus session left out).

Usage (after ``dvc repro``):
    python analysis/feature_validation.py
Writes reports/analysis/feature_validation.json and prints a table.
"""

from __future__ import annotations

import json

import lightgbm as lgb
import numpy as np
import pandas as pd
from sklearn.model_selection import KFold, LeaveOneGroupOut, cross_val_score

from contactguard import paths
from contactguard.io import write_json_atomically

OUT = paths.REPORTS / "analysis" / "feature_validation.json"
PARAMS = {"n_estimators": 100, "max_depth": 5, "learning_rate": 0.2, "num_leaves": 31, "n_jobs": 2, "verbose": -1}


def scores(x: np.ndarray, y: np.ndarray, groups: np.ndarray) -> dict[str, float]:
    model = lgb.LGBMClassifier(**PARAMS, random_state=0)
    kfold = cross_val_score(model, x, y, cv=KFold(4, shuffle=True, random_state=0))
    grouped = cross_val_score(model, x, y, cv=LeaveOneGroupOut(), groups=groups)
    return {
        "kfold_mean": round(float(kfold.mean()), 4),
        "kfold_std": round(float(kfold.std()), 4),
        "grouped_mean": round(float(grouped.mean()), 4),
        "grouped_std": round(float(grouped.std()), 4),
        "grouped_by_fold": dict(zip(sorted(np.unique(groups)), (round(float(v), 4) for v in grouped))),
    }


def main() -> int:
    offline = pd.read_parquet(paths.PROCESSED / "offline.parquet")
    spec = json.loads((paths.PROCESSED / "dataset.json").read_text())
    fbg = pd.read_parquet(paths.FBG)
    raw_cols = [c for c in fbg.columns if c not in ("session_id", "t_ns")]
    table = offline.merge(fbg, on=["session_id", "t_ns"], how="left", validate="one_to_one")
    shape_cols = [c for c in offline.columns if "_shape_" in c or c == "bend_norm_ppm"]
    report: dict[str, object] = {"model": {"library": "lightgbm", **PARAMS}, "feature_spec": spec.get("features")}
    for protocol, rows in (("all_offline", table), ("paper_five_placements", table[~table.placement_id.str.startswith("probe")])):
        y = rows.label.to_numpy()
        groups = rows.placement_id.to_numpy()
        report[protocol] = {
            "rows": len(rows),
            "raw": scores(rows[raw_cols].to_numpy(), y, groups),
            "shape": scores(rows[shape_cols].to_numpy(), y, groups),
        }
    write_json_atomically(report, OUT)
    print(f"{'protocol':<22} {'features':<6} {'shuffled 4-fold':>16} {'leave-one-placement-out':>24}")
    for protocol in ("all_offline", "paper_five_placements"):
        for feats in ("raw", "shape"):
            r = report[protocol][feats]
            print(f"{protocol:<22} {feats:<6} {100 * r['kfold_mean']:>8.1f} ± {100 * r['kfold_std']:<4.1f} "
                  f"{100 * r['grouped_mean']:>15.1f} ± {100 * r['grouped_std']:<4.1f}")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
