"""Where along the body, once the cables' share of the bending is taken out
(issue 13, item 5: what the recorded cable tensions add).

A contact beyond the last grating bends every node as a cable moment would,
so from curvature alone location and cable moment trade off
(``analysis/location_actuation.py``). The recorded motor state says what the
cables alone would bend: in free motion the bending of each node is, to
within 1 % here, a linear function of the two cables' tensions and strokes.
This fits that map on the **offline free-sweep sessions only** (obstacle
removed, no contact; a lab records them in a minute), by least squares from
``[1, T_left - T_right, T_left + T_right, stroke_left - stroke_right]`` to the
six bending components (``n<k>_bend_{x,y}_ppm``, the pipeline's own
``bending`` features against the fitted reference), and takes the
**residual** of every sample: the bending the contact adds. Location inputs:

- ``fbg``: the dataset's features (what ships);
- ``fbg+tensions``: plus the recorded tensions and strokes as they are
  (``align.features.actuation``, what the pipeline offers);
- ``fbg+residuals``: plus the six residuals, their profile (each divided by
  their norm) and the norm.

The same inputs for force (the recording's force topic ``gt_force_n``, as
``train``'s force regressor): median relative error on the unseen rows above
``evaluate.location.force_min_n``.

The location regressor is the champion library's (LightGBM, the first
configuration of ``model.regression``'s grid, as
``analysis/location_actuation.py``), trained on the rows the camera labels
a contact (the vision arc length ``label_s_mm``, as ``train``). Scored two
ways: out of fold on the offline sessions (GroupKFold over placements,
``model.regression.group_folds``), and, trained on every offline contact
row, on the unseen sessions' rows the camera labels a contact, by material;
both against the simulator's true arc length ``gt_s_mm``. The unseen
figures are a final report of an optional input: nothing here is chosen on
them, and the shipped default stays FBG-only (the runner takes no motor
state, docs/online.md).

Usage (after ``dvc repro``):
    nice -n 10 python analysis/location_residuals.py [--out reports/analysis/location_residuals.json]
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
from contactguard.dataset.actuation import cable_design, cable_residuals, fit_cable_model, merge_actuation, motor_names_of
from contactguard.dataset.config import FeatureSpec
from contactguard.errors import DatasetError
from contactguard.io import write_json_atomically
from contactguard.learners.base import Knobs
from contactguard.learners.regressor import Regressor
from contactguard.training.regression import error_stats, out_of_fold
from contactguard.tuning.data import sample_rows

sys.path.insert(0, str(Path(__file__).resolve().parent))
from temporal_features import features as stream_features  # noqa: E402 (the pipeline's recomputation)

ACTUATION = ["tension_left_n", "tension_right_n", "position_left_m", "position_right_m"]


def cable_inputs(d: pd.DataFrame) -> np.ndarray:
    """What the cables alone bend by (``dataset.actuation.CABLE_INPUTS``): tension difference, tension sum, stroke difference."""
    return np.column_stack([
        d["tension_left_n"] - d["tension_right_n"], d["tension_left_n"] + d["tension_right_n"], d["position_left_m"] - d["position_right_m"],
    ])


def with_bending_and_motors(table: pd.DataFrame, fbg: pd.DataFrame, motors: pd.DataFrame, spec: FeatureSpec, channels: list[str]) -> pd.DataFrame:
    """``table``'s rows that have a motor state, with the bending features and
    the motor positions and tensions (``merge_actuation``, as ``align``)."""
    bend = stream_features(table, fbg, spec, channels)
    table = pd.concat([table.reset_index(drop=True), bend.reset_index(drop=True)], axis=1)
    recorded = FeatureSpec(actuation=True, actuation_signals=("position", "tension"))
    names = motor_names_of(motors)
    if names != ["left", "right"]:
        raise DatasetError(f"location_residuals: {paths.MOTORS} has motors {names}; the cable model here is the rig's two, left and right")
    by = dict(tuple(motors.groupby("session_id", sort=False)))
    parts = []
    for sid, rows in table.groupby("session_id", sort=False):
        block, has = merge_actuation(rows["t_ns"].to_numpy(np.int64), by.get(sid), recorded, names, str(sid))
        parts.append(pd.concat([rows[has].reset_index(drop=True), block], axis=1))
    return pd.concat(parts, ignore_index=True)


def add_residuals(d: pd.DataFrame, bend_cols: list[str], coef: np.ndarray) -> list[str]:
    """The residual columns, as align's ``cable_residual`` (``dataset.actuation.cable_residuals``)."""
    cols = [f"{c}_res" for c in bend_cols]
    names = [*cols, *(f"{c}_prof" for c in cols), "res_norm_ppm"]
    d[names] = cable_residuals(d[bend_cols].to_numpy(), cable_inputs(d), coef)
    return names


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=paths.REPORTS / "analysis" / "location_residuals.json")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    params = load_params()
    cfg = params.model.regression
    meta = json.loads(paths.DATASET_JSON.read_text())
    channels = list(meta["channel_names"])
    fbg = pd.read_parquet(paths.FBG, columns=["session_id", "t_ns", *channels])
    motors = pd.read_parquet(paths.MOTORS)
    spec = FeatureSpec.model_validate({**meta["features"], "bending": True, "shape": False, "temporal": {"lags_ms": []}})
    offline = with_bending_and_motors(pd.read_parquet(paths.OFFLINE), fbg, motors, spec, channels)
    unseen = with_bending_and_motors(pd.read_parquet(paths.UNSEEN), fbg, motors, spec, channels)
    bend_cols = [c for c in offline.columns if c.endswith("_ppm") and "_bend_" in c]
    free = offline[offline["placement_id"].astype(str).str.startswith("free")]
    if free.empty:
        raise DatasetError("location_residuals: no offline free-sweep session (sim.offline_free_sessions) to calibrate the cables' share on")
    coef = fit_cable_model(free[bend_cols].to_numpy(), cable_inputs(free))
    fit = free[bend_cols].to_numpy() - cable_design(cable_inputs(free)) @ coef
    res_cols = add_residuals(offline, bend_cols, coef)
    add_residuals(unseen, bend_cols, coef)
    fbg_cols = list(meta["feature_columns"])
    variants = {"fbg": fbg_cols, "fbg+tensions": fbg_cols + ACTUATION, "fbg+residuals": fbg_cols + res_cols}
    knobs = Knobs(n_estimators=cfg.n_estimators[0], max_depth=cfg.max_depth[-1], learning_rate=cfg.learning_rate[0])
    contact = offline[(offline["label"] == 1) & offline["label_s_mm"].notna()].reset_index(drop=True)
    oof_rows = sample_rows(len(contact), cfg.max_rows, params.seed)
    fit_rows = sample_rows(len(contact), cfg.fit_max_rows, params.seed + 1)
    test = unseen[(unseen["label"] == 1) & unseen["gt_s_mm"].notna()].reset_index(drop=True)
    report: dict[str, Any] = {
        "model": f"lightgbm {knobs.label()}",
        "calibration": {
            "sessions": sorted(free["session_id"].unique().tolist()),
            "samples": len(free),
            "inputs": ["1", "T_left - T_right", "T_left + T_right", "stroke_left - stroke_right"],
            "bending_rms_ppm": dict(zip(bend_cols, np.sqrt((free[bend_cols].to_numpy() ** 2).mean(axis=0)).round(1).tolist(), strict=True)),
            "residual_rms_ppm": dict(zip(bend_cols, np.sqrt((fit**2).mean(axis=0)).round(1).tolist(), strict=True)),
        },
        "out_of_fold": f"GroupKFold({cfg.group_folds}) over placements, {len(oof_rows)} offline contact rows",
        "unseen_rows": len(test),
        "variants": {},
    }
    kind = np.where(contact["placement_id"].astype(str).str.startswith("probe"), "stylus", "placement")
    for name, cols in variants.items():
        c = contact.iloc[oof_rows].reset_index(drop=True)
        k = kind[oof_rows]
        pred = out_of_fold("lightgbm", knobs, c[cols].to_numpy(np.float32), c["label_s_mm"].to_numpy(), c["placement_id"].astype(str).to_numpy(), cfg, params.seed, params.model.n_threads)
        ok = np.isfinite(c["gt_s_mm"].to_numpy())
        err = pred - c["gt_s_mm"].to_numpy()
        reg = Regressor("lightgbm", knobs, seed=params.seed, n_threads=params.model.n_threads)
        reg.fit(contact.iloc[fit_rows][cols].to_numpy(np.float32), contact.iloc[fit_rows]["label_s_mm"].to_numpy())
        err_u = reg.predict(test[cols].to_numpy(np.float32)) - test["gt_s_mm"].to_numpy()
        # force (the recording's force topic, as train's force regressor), contacts above evaluate.location.force_min_n
        fmin = params.evaluate.location.force_min_n
        frc = contact.iloc[fit_rows]
        frc = frc[frc["gt_force_n"].notna()]
        freg = Regressor("lightgbm", knobs, seed=params.seed, n_threads=params.model.n_threads).fit(frc[cols].to_numpy(np.float32), frc["gt_force_n"].to_numpy())
        ft = test[test["gt_force_n"].to_numpy() > fmin]
        rel = np.abs(freg.predict(ft[cols].to_numpy(np.float32)) - ft["gt_force_n"].to_numpy()) / ft["gt_force_n"].to_numpy()
        entry = {
            "inputs": len(cols),
            "unseen_force_median_abs_pct": round(100 * float(np.median(rel)), 1),
            "unseen_force_by_material_median_abs_pct": {
                m: round(100 * float(np.median(rel[ft["material"].to_numpy() == m])), 1) for m in sorted(ft["material"].unique())
            },
            "out_of_fold_vs_ground_truth": error_stats(err[ok]),
            "out_of_fold_by_kind": {kk: error_stats(err[ok & (k == kk)]) for kk in ("placement", "stylus")},
            "unseen_vs_ground_truth": error_stats(err_u),
            "unseen_by_material": {m: error_stats(err_u[test["material"].to_numpy() == m]) for m in sorted(test["material"].unique())},
        }
        report["variants"][name] = entry
        o, u = entry["out_of_fold_vs_ground_truth"], entry["unseen_vs_ground_truth"]
        mats = ", ".join(f"{m} {v['median_abs']:.1f}" for m, v in entry["unseen_by_material"].items())
        print(
            f"{name:15s} out of fold median {o['median_abs']:.2f} p90 {o['p90_abs']:.2f} mm | unseen median {u['median_abs']:.2f} p90 {u['p90_abs']:.2f} mm ({mats})"
            f" | unseen force median {entry['unseen_force_median_abs_pct']:.0f} % {entry['unseen_force_by_material_median_abs_pct']}",
            flush=True,
        )
    report["seconds"] = round(time.perf_counter() - t0, 1)
    write_json_atomically(report, args.out)
    print(f"calibration on {len(free)} free-sweep samples: residual rms {report['calibration']['residual_rms_ppm']} ppm")
    print(f"wrote {args.out} ({report['seconds']} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
