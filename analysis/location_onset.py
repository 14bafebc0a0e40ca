"""Onset-referenced curvature changes for the contact location (issue 13).

On the offline sessions only (never the unseen ones). For a contact force F at
arc length L, the bending at grating i (at s_i = 8, 17.5, 27 mm) is
kappa_i = c + F max(L - s_i, 0) / EI: from the absolute profile, L and the
cable moment c trade off beyond the last grating. The *change* since just
before the contact, dkappa_i = dF max(L - s_i, 0) / EI, has no c (if the cable
moment changes little during the contact) and its zero crossing is L.

For each contact event (a run of ``label`` = 1 in a session) the reference is
the sample ``lookback`` before the last contact-free sample (causal: a runner
can hold it from its temporal window; online the onset is the detector's,
about 20 ms after the label's). Inputs, on the same seeded contact rows:

- ``today``: the dataset's feature columns (what the regressor uses);
- ``today+onset<lb>``: plus the shape features, ``bend_norm_ppm`` and the
  per-node bending vectors (shape x norm) minus their values at the reference;
- ``physics_line<lb>``: no learning: the zero crossing of a line through
  (s_i, dkappa_i) along the change's main direction, clipped to [0, 35] mm;
- ``physics_hinge<lb>``: no learning: the L in [8, 35] mm whose profile
  max(L - s_i, 0) fits the three changes best (least squares);
- ``physics_held<lb>``: the same with the cable moment's change that a held
  stroke implies (the rig's cables are stiff springs on stroke-controlled
  motors, tied at the tip: the tip angle, the integral of kappa, stays put, so
  dc = -dF L^2 / (2 EI 35 mm)): profile max(L - s_i, 0) - L^2 / 70 mm;
- ``today+onset<lb>+physics``: the onset deltas and the three estimates as features;
- ``today+onset150ms+physics+actuation``: plus the changes of the differential
  cable stroke and tension since the reference (``../interim/motors.parquet``
  beside the data folder; skipped without it), and the stroke change per kind.

The learned ones are LightGBM (the first configuration of ``model.regression``'s
grid, as analysis/location_actuation.py), trained on the vision label
(``label_s_mm``), out of fold over placements, two ways: GroupKFold
(``model.regression.group_folds``; which placements share a fold moves the
figures by mm with 8 placements) and leave-one-placement-out; scored against
the simulator's truth (``gt_s_mm``): median / p90 |error| (mm), by true arc
length (2.5 mm bins) and by time since the label's onset. The onset variants
are also scored with the test rows' reference shifted by -30 / +30 ms (the
models trained on the nominal one): the sensitivity to the detector's onset.

Usage: ``nice -n 10 python analysis/location_onset.py [PROCESSED_DIR] [--out PATH]``
(default data/processed, after `dvc repro`; writes reports/analysis/location_onset.json).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from sklearn.model_selection import GroupKFold, LeaveOneGroupOut

from contactguard import paths
from contactguard.config import load_params
from contactguard.io import write_json_atomically
from contactguard.learners.base import Knobs
from contactguard.learners.regressor import Regressor
from contactguard.training.regression import error_stats

OUT = paths.REPORTS / "analysis" / "location_onset.json"
DEFAULT_DATA = paths.PROCESSED
NODES_MM = np.array([8.0, 17.5, 27.0])  # fbg.node_positions_mm, nodes n0, n1, n2
CM_MM = 35.0
LOOKBACKS_MS = (50, 150, 300)
SHIFTS_MS = (-30, 30)
SHAPE = [f"n{k}_shape_{a}" for k in range(3) for a in "xy"] + ["bend_norm_ppm"]
BEND = [f"n{k}_bend_{a}" for k in range(3) for a in "xy"]
HINGE_L = np.arange(8.05, CM_MM + 1e-9, 0.1)
PHYSICS = ("line", "hinge", "held")


def by_bins(err: np.ndarray, x: np.ndarray, edges: list[float], unit: str) -> dict[str, Any]:
    out = {}
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (x >= lo) & ((x < hi) | (hi == edges[-1]) & (x <= hi))
        if m.sum() >= 20:
            out[f"{lo:g}-{hi:g}{unit}"] = error_stats(err[m])
    return out


def onset_reference(table: pd.DataFrame, lookback_ms: float) -> tuple[np.ndarray, np.ndarray]:
    """Per row: the index of its event's reference sample (-1 outside events or
    before the session's start) and the time since the label's onset (s)."""
    ref = np.full(len(table), -1, np.int64)
    since = np.full(len(table), np.nan)
    for _, idx in table.groupby("session_id", sort=False).indices.items():
        t = table["t_ns"].to_numpy()[idx]
        y = table["label"].to_numpy()[idx]
        starts = np.flatnonzero((y == 1) & np.r_[True, y[:-1] != 1])
        ends = np.r_[np.flatnonzero((y != 1) & np.r_[False, y[:-1] == 1]), len(y)][: len(starts)]
        for a, b in zip(starts, ends):
            if a == 0:
                continue  # no contact-free sample before it
            j = np.searchsorted(t, t[a - 1] - lookback_ms * 1e6, side="right") - 1
            if j >= 0:
                ref[idx[a:b]] = idx[j]
            since[idx[a:b]] = (t[a:b] - t[a]) / 1e9
    return ref, since


def deltas(table: pd.DataFrame, ref: np.ndarray) -> np.ndarray:
    cur = table[SHAPE + BEND].to_numpy(np.float64)
    out = np.full_like(cur, np.nan)
    ok = ref >= 0
    out[ok] = cur[ok] - cur[ref[ok]]
    return out


def _profile_fit(Dk: np.ndarray, H: np.ndarray) -> np.ndarray:
    """The candidate L whose profile (candidates x nodes) fits the changes best, any scale and direction."""
    proj = np.einsum("gk,nkc->ngc", H, Dk)
    score = (proj**2).sum(axis=2) / (H**2).sum(axis=1)[None, :]
    return HINGE_L[np.argmax(score, axis=1)]


def physics(d_bend: np.ndarray) -> np.ndarray:
    """Line zero crossing, hinge and held-stroke fits of the per-node bending changes, (rows, 3)."""
    D = d_bend.reshape(-1, 3, 2)
    out = np.full((len(D), len(PHYSICS)), np.nan)
    ok = np.isfinite(D).all(axis=(1, 2))
    Dk = D[ok]
    # main direction of the change: first right singular vector, signed toward the base node's change
    _, _, vt = np.linalg.svd(Dk)
    u = vt[:, 0, :]
    p = np.einsum("nkc,nc->nk", Dk, u)
    p *= np.where(p[:, :1] < 0, -1.0, 1.0)
    sc = NODES_MM - NODES_MM.mean()
    slope = p @ sc / (sc @ sc)
    icpt = p.mean(axis=1) - slope * NODES_MM.mean()
    with np.errstate(divide="ignore", invalid="ignore"):
        L = np.where(slope < 0, -icpt / slope, CM_MM)  # a non-falling profile: beyond the tip
    out[ok, 0] = np.clip(L, 0.0, CM_MM)
    H = np.maximum(HINGE_L[:, None] - NODES_MM[None, :], 0.0)  # candidates x nodes
    out[ok, 1] = _profile_fit(Dk, H)
    out[ok, 2] = _profile_fit(Dk, H - HINGE_L[:, None] ** 2 / (2 * CM_MM))
    return out


def oof(knobs: Knobs, X: np.ndarray, y: np.ndarray, groups: np.ndarray, cv: Any, seed: int, tests: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Out-of-fold predictions of ``X`` and of each matrix in ``tests`` (same rows, other features)
    from a LightGBM regressor trained on ``X`` without the test rows' placements."""
    pred = {k: np.full(len(y), np.nan) for k in ["nominal", *tests]}
    for tr, te in cv.split(X, y, groups):
        model = Regressor("lightgbm", knobs, seed=seed, n_threads=1).fit(X[tr], y[tr])
        pred["nominal"][te] = model.predict(X[te])
        for k, Xt in tests.items():
            pred[k][te] = model.predict(Xt[te])
    return pred


def scored(pred: np.ndarray, s_true: np.ndarray, since: np.ndarray, kind: np.ndarray, label: np.ndarray) -> dict[str, Any]:
    err = pred - s_true
    return {
        "vs_ground_truth": error_stats(err),
        "vs_vision": error_stats(pred - label),
        "by_kind": {str(k): error_stats(err[kind == k]) for k in sorted(set(kind))},
        "by_true_arc_length": by_bins(err, s_true, list(np.arange(0.0, CM_MM + 0.1, 2.5)), "mm"),
        "by_time_since_onset": by_bins(err, since, [0.0, 0.1, 0.3, 1.0, 3.0, 1e3], "s"),
    }


def actuation_deltas(table: pd.DataFrame, motors_path: Path, ref: np.ndarray) -> np.ndarray | None:
    """Per row: the change of the differential cable stroke (u_left - u_right) / 2 (mm) and of
    the tension difference T_left - T_right (N) since its reference; None without motors.parquet."""
    if not motors_path.exists():
        return None
    m = pd.read_parquet(motors_path).sort_values("t_ns")
    m["stroke_mm"] = 500.0 * (m["position_left_m"] - m["position_right_m"])
    m["tension_diff_n"] = m["tension_left_n"] - m["tension_right_n"]
    t = table[["session_id", "t_ns"]].assign(i=np.arange(len(table))).sort_values("t_ns")
    u = pd.merge_asof(t, m[["session_id", "t_ns", "stroke_mm", "tension_diff_n"]], on="t_ns", by="session_id", direction="nearest", tolerance=int(5e6))
    a = u.sort_values("i")[["stroke_mm", "tension_diff_n"]].to_numpy()
    out = np.full_like(a, np.nan)
    ok = ref >= 0
    out[ok] = a[ok] - a[ref[ok]]
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", nargs="?", type=Path, default=DEFAULT_DATA, help="folder with offline.parquet and dataset.json")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    for f in ("dataset.json", "offline.parquet"):
        if not (args.data / f).exists():
            raise SystemExit(f"{args.data / f}: not found; pass the folder of a built dataset (dvc repro dataset) as PROCESSED_DIR")
    params = load_params()
    cfg = params.model.regression
    spec = json.loads((args.data / "dataset.json").read_text())
    table = pd.read_parquet(args.data / "offline.parquet").reset_index(drop=True)
    table = table.sort_values(["session_id", "t_ns"], kind="stable").reset_index(drop=True)
    cols = list(spec["feature_columns"])
    for k in range(3):  # the bending vector back from the shape features: b = shape x N
        for a in "xy":
            table[f"n{k}_bend_{a}"] = table[f"n{k}_shape_{a}"] * table["bend_norm_ppm"]
    rows_all = np.flatnonzero((table[spec["label"]] == 1).to_numpy() & table[spec["location_label"]].notna().to_numpy() & table["gt_s_mm"].notna().to_numpy())
    rng = np.random.default_rng(params.seed)
    rows = np.sort(rng.choice(rows_all, min(len(rows_all), cfg.max_rows or len(rows_all)), replace=False))
    sub = table.iloc[rows].reset_index(drop=True)
    y = sub[spec["location_label"]].to_numpy(np.float64)
    s_true = sub["gt_s_mm"].to_numpy(np.float64)
    groups = sub[spec["group"]].astype(str).to_numpy()
    base = sub[cols].to_numpy(np.float64)
    knobs = Knobs(n_estimators=cfg.n_estimators[0], max_depth=cfg.max_depth[-1], learning_rate=cfg.learning_rate[0])
    result: dict[str, Any] = {
        "data": str(args.data),
        "sessions": "offline only",
        "model": f"lightgbm {knobs.label()}, trained on {spec['location_label']}, scored against gt_s_mm",
        "folds": f"GroupKFold({cfg.group_folds}) (as analysis/location_actuation.py) and leave-one-placement-out, over {spec['group']} ({len(np.unique(groups))} placements with contacts)",
        "rows": int(len(sub)),
        "nodes_mm": NODES_MM.tolist(),
        "variants": {},
    }
    _, since_all = onset_reference(table, 0.0)
    since = since_all[rows]
    kind = np.where(pd.Series(groups).str.startswith("probe"), "stylus", "obstacle")
    ev = (since, kind, y)
    V = result["variants"]
    schemes = {f"groupkfold{cfg.group_folds}": GroupKFold(n_splits=cfg.group_folds), "leave_one_placement_out": LeaveOneGroupOut()}

    def learned(X: np.ndarray, tests: dict[str, np.ndarray]) -> dict[str, Any]:
        out: dict[str, Any] = {"inputs": X.shape[1]}
        for scheme, cv in schemes.items():
            pred = oof(knobs, X, y, groups, cv, params.seed, tests)
            out[scheme] = scored(pred["nominal"], s_true, *ev)
            out[scheme].update({f"reference_shift_{k}": error_stats(pred[k] - s_true) for k in tests})
        return out

    V["today"] = learned(base, {})
    n_d = len(SHAPE) + len(BEND)
    for lb in LOOKBACKS_MS:
        feats: dict[str, np.ndarray] = {}
        for shift in (0, *SHIFTS_MS):
            ref_all, _ = onset_reference(table, lb - shift)  # a later onset (+shift) is a shorter lookback from the label's
            d = deltas(table, ref_all)[rows]
            feats[f"{shift:+d}ms"] = np.column_stack([d, physics(d[:, len(SHAPE):])])
        nom = feats["+0ms"]
        for j, name in enumerate(PHYSICS):
            est = nom[:, n_d + j]
            ok = np.isfinite(est)
            r = V[f"physics_{name}{lb}ms"] = {"inputs": 0, "rows_with_reference": int(ok.sum())}
            r.update(scored(est[ok], s_true[ok], since[ok], kind[ok], y[ok]))
            for shift in SHIFTS_MS:
                e = feats[f"{shift:+d}ms"][:, n_d + j]
                r[f"reference_shift_{shift:+d}ms"] = error_stats((e - s_true)[np.isfinite(e)])
        for name, width in ((f"today+onset{lb}ms", n_d), (f"today+onset{lb}ms+physics", n_d + len(PHYSICS))):
            V[name] = learned(np.column_stack([base, nom[:, :width]]), {f"{s:+d}ms": np.column_stack([base, feats[f"{s:+d}ms"][:, :width]]) for s in SHIFTS_MS})
        act = actuation_deltas(table, args.data.parent / "interim" / "motors.parquet", onset_reference(table, lb)[0]) if lb == 150 else None
        if act is not None:  # what the held-stroke assumption needs ~0, and the model with it
            a = np.abs(act[rows, 0])
            result["stroke_change_since_reference_150ms_mm"] = {k: error_stats(a[(kind == k) & np.isfinite(a)]) for k in ("obstacle", "stylus")}
            V[f"today+onset{lb}ms+physics+actuation"] = learned(np.column_stack([base, nom, act[rows]]), {})
        print(f"lookback {lb} ms done", flush=True)
    write_json_atomically(result, args.out)
    print(f"{'variant':36s} {'folds':>10s} |error| vs truth, mm: median  p90 | obstacle  stylus (median) | reference -30/+30 ms (median)")
    for name, v in V.items():
        for scheme, r in ([(x, v[x]) for x in schemes] if "inputs" in v and v["inputs"] else [("none", v)]):
            g, k = r["vs_ground_truth"], r["by_kind"]
            sh = "  ".join(f"{r[x]['median_abs']:.2f}" for x in r if x.startswith("reference_shift"))
            print(f"{name:36s} {scheme[:10]:>10s} {g['median_abs']:16.2f} {g['p90_abs']:5.2f} | {k['obstacle']['median_abs']:8.2f} {k['stylus']['median_abs']:7.2f} | {sh}")
    print("|stroke change| since the 150 ms reference (mm):", {k: round(v["median_abs"], 3) for k, v in result.get("stroke_change_since_reference_150ms_mm", {}).items()})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
