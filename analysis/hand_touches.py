"""Which of the simulated hand's touches the trained models detect, by the side
of the bent CM the finger presses on.

Every offline contact is the CM bending into a fixed ABS obstacle: the
obstacle always meets the inner (concave) side of the bend, and pushes the CM
back toward straight. A hand can also press on the outer (convex) side and
push the CM further into its bend, a contact the offline data never shows.
This script lists each touch of the unseen hand session with that side (from
the simulator's own plan for the current params), the force the simulator
recorded, and per library the highest probability during the touch and
whether the hysteresis decision detected it (as the evaluate stage matches
events). Simulated data only.

Usage (after ``dvc repro``):
    python analysis/hand_touches.py            # each model's own thresholds
    python analysis/hand_touches.py --on 0.3   # every model at on=0.3, off=on-0.2
Writes reports/analysis/hand_touches.json (with the models' own thresholds
only) and prints a table.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
import pandas as pd

from contactguard import paths
from contactguard.config import load_params
from contactguard.decision import Thresholds, apply_hysteresis
from contactguard import artifact
from contactguard.io import write_json_atomically
from contactguard.rig.scenarios import build_rig, plan_sessions, touch_side, touches_with_bends

OUT = paths.REPORTS / "analysis" / "hand_touches.json"


def thresholds(own: Thresholds, on: float | None) -> Thresholds:
    return own if on is None else Thresholds(on=on, off=max(0.05, on - 0.2), min_hold_s=own.min_hold_s)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--on", type=float, help="use this on-threshold (off = on - 0.2) for every model instead of its own")
    args = ap.parse_args(argv)
    params = load_params()
    if params.source.kind != "sim":
        print("error: this analysis needs the simulator's plan; set source=sim", file=sys.stderr)
        return 2
    cfg = params.sim
    rig = build_rig(cfg)
    unseen = pd.read_parquet(paths.UNSEEN)
    truth = pd.read_parquet(paths.INTERIM / "ground_truth.parquet")
    models = {lib: artifact.load(paths.model_dir(lib), n_threads=params.model.n_threads) for lib in params.model.libraries}
    tol_ns = int(params.evaluate.events.match_tolerance_s * 1e9)
    rows = []
    for plan in plan_sessions(cfg, rig):
        if plan.material != "hand":
            continue
        table = unseen[unseen.session_id == plan.session_id].sort_values("t_ns")
        gt = truth[truth.session_id == plan.session_id].sort_values("t_ns")
        if table.empty or gt.empty:
            continue
        t = table.t_ns.to_numpy(np.int64)
        t0 = int(gt.t_ns.iloc[0])  # the session's first sample is its t = 0
        probs = {lib: m.probabilities(table) for lib, m in models.items()}
        decisions = {lib: apply_hysteresis(probs[lib], t, thresholds(m.required_thresholds(), args.on)) for lib, m in models.items()}
        for touch, bend in touches_with_bends(plan):
            lo, hi = t0 + int(touch.t_start_s * 1e9), t0 + int(touch.t_end_s * 1e9)
            if hi > t[-1]:
                continue  # the session ended before the touch did
            g = gt[(gt.t_ns >= lo) & (gt.t_ns <= hi)]
            sel = (t >= lo) & (t <= hi)
            wide = (t >= lo - tol_ns) & (t <= hi + tol_ns)
            rows.append({
                "session_id": plan.session_id,
                "t_start_s": round(touch.t_start_s, 2),
                "side": touch_side(rig, touch, bend),
                "bend_deg": round(float(np.rad2deg(bend)), 1),
                "s_mm": round(1e3 * touch.s_m, 1),
                "depth_mm": round(1e3 * touch.depth_m, 1),
                "max_force_n": round(float(g.force_n.max()), 3) if len(g) else None,
                "vision_contact_share": round(float(table.label.to_numpy()[sel].mean()), 3) if sel.any() else None,
                "max_probability": {lib: round(float(p[sel].max()), 3) for lib, p in probs.items()},
                "detected": {lib: bool(d[wide].any()) for lib, d in decisions.items()},
            })
    if not rows:
        print("error: no hand touch found in the unseen sessions; check sim.unseen", file=sys.stderr)
        return 2
    by_side: dict[str, dict[str, int]] = {}
    for r in rows:
        s = by_side.setdefault(r["side"], {"touches": 0} | {lib: 0 for lib in models})
        s["touches"] += 1
        for lib, hit in r["detected"].items():
            s[lib] += int(hit)
    if args.on is None:
        write_json_atomically({"touches": rows, "detected_by_side": by_side}, OUT)
    libs = list(models)
    print(f"{'t (s)':>6} {'side':5} {'bend':>6} {'s mm':>5} {'F N':>6} | " + " | ".join(f"{lib:>12}" for lib in libs))
    for r in rows:
        cells = [f"{r['max_probability'][lib]:.2f} {'hit ' if r['detected'][lib] else 'MISS'}".rjust(12) for lib in libs]
        print(f"{r['t_start_s']:6.2f} {r['side']:5} {r['bend_deg']:+6.1f} {r['s_mm']:5.1f} {r['max_force_n'] or 0:6.2f} | " + " | ".join(cells))
    for side, s in sorted(by_side.items()):
        print(f"{side}: {s['touches']} touches; detected " + ", ".join(f"{lib} {s[lib]}" for lib in libs))
    print(f"wrote {OUT}" if args.on is None else f"on={args.on}: nothing written")
    return 0


if __name__ == "__main__":
    sys.exit(main())
