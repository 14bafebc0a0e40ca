"""How the vision labels depend on the true gap between the CM and the
obstacle: the camera's resolution limit behind the label agreement.

For every labelled frame of the simulated dataset this re-solves the session
exactly as the simulator did (same plan, same times, same warm starts) and
measures the true gap at the frame's scene time: the smallest distance from
the rod's surface (the tube of the rod's radius around its centreline) to the
obstacle, in camera pixels, negative when they overlap. It then reports

- the labels' collision rate by gap bin (the resolution curve: how large a
  gap the labeller needs to see the CM and the obstacle apart);
- the frames with a true gap in (0, g] for a few g: frames a rule that cannot
  see gaps below g labels as collisions although the simulator has no
  contact, i.e. the error floor of such a rule;
- where the label's errors are, by gap.

Simulated data only. Usage (after ``dvc repro``):
    python analysis/label_resolution.py
Writes reports/analysis/label_resolution.json and prints a table.
"""

from __future__ import annotations

import sys

import numpy as np
import pandas as pd

from contactguard import paths
from contactguard.config import load_params
from contactguard.io import write_json_atomically
from contactguard.rig.geometry import rod_surface_gap
from contactguard.rig.kernel import ABSENT, shape_from_row
from contactguard.rig.scenarios import SessionPlan, build_rig, plan_sessions
from contactguard.rig.simulator import sample_times, session_streams, solve_plan

OUT = paths.REPORTS / "analysis" / "label_resolution.json"
GAP_EDGES_PX = np.array([-np.inf, 0.0, 0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0, np.inf])
FLOORS_PX = (0.1, 0.25, 0.5, 1.0)
def frame_gaps(plan: SessionPlan, params, rig) -> pd.DataFrame:
    """The true gap (px) and contact at each camera frame of ``plan``, solved
    at the times and in the order ``simulator.simulate_session`` solves them."""
    cfg = params.sim
    t_fbg, t_cam = sample_times(plan, cfg, session_streams(plan.seed)["camera"])
    n_fbg, n_cam = len(t_fbg), len(t_cam)
    solved = solve_plan(plan, cfg, rig, np.concatenate([t_fbg, t_cam]))
    zero = np.zeros((1, 2))
    px_per_m = cfg.camera.px_per_mm * 1e3
    gaps = np.full(n_cam, np.inf)
    for i in range(n_cam):
        k = n_fbg + i
        if plan.obstacle is not None:
            shape = plan.obstacle
        elif solved.shapes[k, 0, 0] != ABSENT:
            shape = shape_from_row(solved.shapes[k, 0])
        else:
            continue  # the hand is away
        gaps[i] = rod_surface_gap(np.vstack([zero, solved.points_m[k]]), rig.rod.radius_m, shape) * px_per_m
    return pd.DataFrame({
        "session_id": plan.session_id,
        "material": plan.material,
        "frame_index": np.arange(n_cam),
        "gap_px": gaps,
        "contact": (solved.penetration_m[n_fbg:] > 0).astype(np.int8),
    })


def bin_label(lo: float, hi: float) -> str:
    return f"({lo:g}, {hi:g}]" if np.isfinite(lo) else f"<= {hi:g}"


def main() -> int:
    params = load_params()
    if params.source.kind != "sim":
        print("error: this analysis needs the simulator's plan; set source=sim", file=sys.stderr)
        return 2
    rig = build_rig(params.sim)
    labels = pd.read_parquet(paths.LABELS, columns=["session_id", "frame_index", "collision", "valid"])
    truth = pd.concat([frame_gaps(p, params, rig) for p in plan_sessions(params.sim, rig)], ignore_index=True)
    df = labels.merge(truth, on=["session_id", "frame_index"], how="inner", validate="one_to_one")
    if len(df) != len(labels):
        print(f"error: {len(labels) - len(df)} labelled frames have no simulated frame; rerun dvc repro", file=sys.stderr)
        return 2
    label = df.collision.to_numpy() == 1
    contact = df.contact.to_numpy() == 1
    gap = df.gap_px.to_numpy()
    n = len(df)

    curve = []
    idx = np.digitize(gap, GAP_EDGES_PX[1:-1], right=True)
    for b in range(len(GAP_EDGES_PX) - 1):
        sel = idx == b
        if not sel.any():
            continue
        curve.append({
            "gap_px": bin_label(GAP_EDGES_PX[b], GAP_EDGES_PX[b + 1]),
            "frames": int(sel.sum()),
            "contact_frames": int(contact[sel].sum()),
            "labelled_collision": int(label[sel].sum()),
            "collision_rate": round(float(label[sel].mean()), 4),
        })

    floors = []
    for g in FLOORS_PX:
        near = (gap > 0) & (gap <= g) & ~contact
        floors.append({
            "gap_at_most_px": g,
            "gap_at_most_mm": round(g / params.sim.camera.px_per_mm, 3),
            "frames": int(near.sum()),
            "fraction_of_frames": round(float(near.mean()), 4),
            "agreement_ceiling": round(1.0 - float(near.mean()), 4),
        })

    fp = label & ~contact
    fn = ~label & contact
    by_material = {
        m: {
            "frames": int((df.material == m).sum()),
            "agreement": round(float((label == contact)[df.material.to_numpy() == m].mean()), 4),
            "false_positive_median_gap_px": (
                round(float(np.median(gap[fp & (df.material.to_numpy() == m)])), 3)
                if (fp & (df.material.to_numpy() == m)).any() else None
            ),
        }
        for m in sorted(df.material.unique())
    }
    report = {
        "frames": n,
        "px_per_mm": params.sim.camera.px_per_mm,
        "blur_sigma_px": params.sim.camera.blur_sigma_px,
        "encoding": params.sim.camera.encoding,
        "agreement_with_contact_at_frame_time": round(float((label == contact).mean()), 4),
        "false_positives": int(fp.sum()),
        "false_negatives": int(fn.sum()),
        "false_positive_gap_px": {
            "median": round(float(np.median(gap[fp])), 3) if fp.any() else None,
            "p90": round(float(np.quantile(gap[fp], 0.9)), 3) if fp.any() else None,
            "at_most_0.25": int((fp & (gap <= 0.25)).sum()),
            "at_most_0.5": int((fp & (gap <= 0.5)).sum()),
            "at_most_1": int((fp & (gap <= 1.0)).sum()),
        },
        "resolution_curve": curve,
        "error_floor_by_unresolved_gap": floors,
        "by_material": by_material,
    }
    write_json_atomically(report, OUT)

    print(f"{n} frames, {params.sim.camera.px_per_mm:g} px/mm, blur sigma {params.sim.camera.blur_sigma_px:g} px")
    print(f"agreement with the contact at the frame's own time: {report['agreement_with_contact_at_frame_time']}")
    print(f"false positives {fp.sum()} (median true gap {report['false_positive_gap_px']['median']} px), "
          f"false negatives {fn.sum()}")
    print(f"{'true gap, px':>16} {'frames':>7} {'contact':>7} {'labelled':>8} {'rate':>6}")
    for r in curve:
        print(f"{r['gap_px']:>16} {r['frames']:>7} {r['contact_frames']:>7} {r['labelled_collision']:>8} {r['collision_rate']:>6.3f}")
    print("frames with a true gap in (0, g] and no contact, and the agreement left if all are mislabelled:")
    for r in floors:
        print(f"  g = {r['gap_at_most_px']:g} px ({r['gap_at_most_mm']:g} mm): {r['frames']} frames "
              f"({100 * r['fraction_of_frames']:.2f} %), ceiling {r['agreement_ceiling']:.4f}")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
