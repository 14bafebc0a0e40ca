"""How well the vision labels match the simulator's ground truth (measurement only).

Each frame is put on the scene clock with the simulator's own record of the
camera clock (``meta.extra["camera_clock"]``), and compared with the ground
truth contact at that instant. This is the only place the labelling looks at
the camera clock's truth, and it only measures: no label depends on it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from contactguard.recordings.sessions_table import camera_clocks

# a ground-truth row counts for a frame when it lies this close (in FBG periods)
_GT_MATCH_PERIODS = 0.75
# label transitions farther than this from a ground-truth transition are not paired with it
MAX_MATCH_FRAMES = 15


def scene_times_ns(stamp_ns: np.ndarray, offset_ns: float, drift_ppm: float) -> np.ndarray:
    """Invert ``stamp = scene + offset + drift_ppm*1e-6*(scene - first_scene)``, the
    first frame's scene time being ``stamp[0] - offset``."""
    stamp = np.asarray(stamp_ns, np.int64)
    if stamp.size == 0:
        return stamp
    first_scene = stamp[0] - offset_ns
    return np.round(first_scene + (stamp - stamp[0]) / (1.0 + drift_ppm * 1e-6)).astype(np.int64)


def _transitions(t_ns: np.ndarray, state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Times (of the first sample in the new state) and directions (+1 onset, -1 release)."""
    d = np.diff(state.astype(np.int8))
    i = np.nonzero(d)[0] + 1
    return t_ns[i], d[i - 1].astype(np.int8)


def _gt_transitions(gt_t: np.ndarray, gt_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    # a ground-truth change happened between two samples: take the midpoint
    d = np.diff(gt_c.astype(np.int8))
    i = np.nonzero(d)[0]
    return (gt_t[i] + gt_t[i + 1]) // 2, d[i].astype(np.int8)


def session_quality(labels: pd.DataFrame, gt: pd.DataFrame, clock: dict[str, float]) -> dict[str, Any]:
    """Agreement and transition lag of one session's labels (sorted by time) with its ground truth."""
    gt = gt.sort_values("t_ns")
    gt_t = gt["t_ns"].to_numpy(np.int64)
    gt_c = gt["contact"].to_numpy().astype(np.int8)
    scene = scene_times_ns(labels["t_ns"].to_numpy(), clock["offset_ns"], clock["drift_ppm"])
    period = float(np.median(np.diff(gt_t))) if gt_t.size > 1 else 1e7
    j = np.clip(np.searchsorted(gt_t, scene), 1, max(gt_t.size - 1, 1))
    left_closer = np.abs(scene - gt_t[j - 1]) <= np.abs(gt_t[j] - scene)
    k = np.where(left_closer, j - 1, j)
    has_gt = np.abs(gt_t[k] - scene) <= _GT_MATCH_PERIODS * period
    truth = gt_c[k]
    label = labels["collision"].to_numpy().astype(np.int8)
    valid = labels["valid"].to_numpy().astype(bool)
    # an invalid frame carries no label: it counts as a disagreement
    agree = (label == truth) & valid
    m = has_gt
    tp = int(np.sum(m & valid & (label == 1) & (truth == 1)))
    tn = int(np.sum(m & valid & (label == 0) & (truth == 0)))
    fp = int(np.sum(m & valid & (label == 1) & (truth == 0)))
    fn = int(np.sum(m & valid & (label == 0) & (truth == 1)))

    frame_period = float(np.median(np.diff(scene))) if scene.size > 1 else np.nan
    lags = _transition_lags(scene[valid], label[valid], gt_t, gt_c, frame_period)
    # location: frames that both the camera and the truth call a contact
    loc_err = np.empty(0)
    if "contact_s_m" in gt.columns and "contact_s_mm" in labels.columns:
        s_true = gt["contact_s_m"].to_numpy(np.float64)[k] * 1e3
        s_vis = labels["contact_s_mm"].to_numpy(np.float64)
        both = m & valid & (label == 1) & (truth == 1) & np.isfinite(s_true) & np.isfinite(s_vis)
        loc_err = s_vis[both] - s_true[both]
    return {
        "_location_error_mm": loc_err,
        "frames": int(len(labels)),
        "frames_with_ground_truth": int(m.sum()),
        "valid_frames": int(valid.sum()),
        "agreeing_frames": int(np.sum(agree & m)),
        "confusion": {"tp": tp, "fp": fp, "fn": fn, "tn": tn},
        "_lags": lags,
    }


def _transition_lags(
    scene: np.ndarray, label: np.ndarray, gt_t: np.ndarray, gt_c: np.ndarray, frame_period: float
) -> dict[str, Any]:
    """Lag of each ground-truth transition's label transition, in frames.

    0 means the label changed at the first frame after the true change (the
    best a camera can do), +1 one frame late, -1 one frame early.
    """
    lt, ld = _transitions(scene, label)
    gtt, gtd = _gt_transitions(gt_t, gt_c)
    # only transitions the camera could see: inside the span of frames
    inside = (gtt > scene[0]) & (gtt <= scene[-1]) if scene.size else np.zeros(0, bool)
    gtt, gtd = gtt[inside], gtd[inside]
    out: dict[str, Any] = {"onset": [], "release": [], "missed": 0, "spurious": 0}
    used = np.zeros(lt.size, bool)
    for t, d in zip(gtt, gtd):
        ideal = int(np.searchsorted(scene, t, side="left"))  # first frame at or after the change
        cand = np.nonzero((ld == d) & ~used)[0]
        if cand.size:
            frame_of = np.searchsorted(scene, lt[cand], side="left")
            best = cand[np.argmin(np.abs(frame_of - ideal))]
            lag = int(np.searchsorted(scene, lt[best], side="left")) - ideal
            if abs(lag) <= MAX_MATCH_FRAMES:
                used[best] = True
                out["onset" if d > 0 else "release"].append(lag)
                continue
        out["missed"] += 1
    out["spurious"] = int((~used).sum())
    return out


def _lag_summary(lags: list[int]) -> dict[str, Any]:
    if not lags:
        return {"n": 0, "mean_frames": None, "median_frames": None, "max_abs_frames": None, "histogram": {}}
    a = np.asarray(lags)
    values, counts = np.unique(a, return_counts=True)
    return {
        "n": int(a.size),
        "mean_frames": float(a.mean()),
        "median_frames": float(np.median(a)),
        "max_abs_frames": int(np.abs(a).max()),
        "histogram": {str(int(v)): int(c) for v, c in zip(values, counts)},
    }


def location_summary(err_mm: np.ndarray, px_per_mm: float | None = None) -> dict[str, Any]:
    """Median, p90 and bias of signed location errors (mm), and the same in pixels."""
    a = np.abs(err_mm)
    if a.size == 0:
        return {"n": 0, "median_abs_mm": None, "p90_abs_mm": None, "mean_mm": None}
    out: dict[str, Any] = {
        "n": int(a.size),
        "median_abs_mm": float(np.median(a)),
        "p90_abs_mm": float(np.quantile(a, 0.9)),
        "mean_mm": float(np.mean(err_mm)),  # bias: + means beyond the true point, towards the tip
    }
    if px_per_mm:
        out["median_abs_px"] = out["median_abs_mm"] * px_per_mm
        out["p90_abs_px"] = out["p90_abs_mm"] * px_per_mm
    return out


def measure(
    labels: pd.DataFrame, sessions: pd.DataFrame, ground_truth: pd.DataFrame | None, px_per_mm: float | None = None
) -> dict[str, Any]:
    """The agreement block of reports/label.json: overall, per session, per material.

    Sessions without ground truth or without a recorded camera clock are
    listed under ``not_measured``.
    """
    clocks = camera_clocks(sessions)
    materials = dict(zip(sessions["session_id"].astype(str), sessions.get("material", pd.Series(dtype=str)).astype(str)))
    per_session: dict[str, Any] = {}
    not_measured: list[str] = []
    gt_groups = dict(tuple(ground_truth.groupby("session_id", sort=False))) if ground_truth is not None and len(ground_truth) else {}
    onsets: list[int] = []
    releases: list[int] = []
    missed = spurious = 0
    by_material: dict[str, dict[str, int]] = {}
    loc_by_material: dict[str, list[np.ndarray]] = {}
    for sid, lab in labels.groupby("session_id", sort=True):
        sid = str(sid)
        if sid not in gt_groups or sid not in clocks:
            not_measured.append(sid)
            continue
        q = session_quality(lab.sort_values("t_ns"), gt_groups[sid], clocks[sid])
        lags = q.pop("_lags")
        loc = q.pop("_location_error_mm")
        loc_by_material.setdefault(materials.get(sid, "?"), []).append(loc)
        q["location_median_abs_mm"] = float(np.median(np.abs(loc))) if loc.size else None
        onsets += lags["onset"]
        releases += lags["release"]
        missed += lags["missed"]
        spurious += lags["spurious"]
        q["agreement"] = q["agreeing_frames"] / q["frames_with_ground_truth"] if q["frames_with_ground_truth"] else None
        q["lag_onset_frames"] = _lag_summary(lags["onset"])["median_frames"]
        q["lag_release_frames"] = _lag_summary(lags["release"])["median_frames"]
        q["missed_transitions"] = lags["missed"]
        q["spurious_transitions"] = lags["spurious"]
        q["material"] = materials.get(sid)
        per_session[sid] = q
        mat = by_material.setdefault(materials.get(sid, "?"), {"frames": 0, "agreeing": 0})
        mat["frames"] += q["frames_with_ground_truth"]
        mat["agreeing"] += q["agreeing_frames"]
    n = sum(q["frames_with_ground_truth"] for q in per_session.values())
    agreeing = sum(q["agreeing_frames"] for q in per_session.values())
    conf = {k: sum(q["confusion"][k] for q in per_session.values()) for k in ("tp", "fp", "fn", "tn")}
    return {
        "agreement_with_ground_truth": agreeing / n if n else None,
        "frames_compared": n,
        "confusion": conf,
        "lag_frames": {
            "onset": _lag_summary(onsets),
            "release": _lag_summary(releases),
            "all": _lag_summary(onsets + releases),
            "missed_transitions": missed,
            "spurious_transitions": spurious,
        },
        "agreement_by_material": {m: (v["agreeing"] / v["frames"] if v["frames"] else None) for m, v in sorted(by_material.items())},
        # the contact point's arc length from the base (vision.arclength) against the
        # simulator's, on frames both call a contact; one pixel is 1/px_per_mm mm
        "location": {
            "pixel_mm": 1.0 / px_per_mm if px_per_mm else None,
            **location_summary(np.concatenate([e for v in loc_by_material.values() for e in v] or [np.empty(0)]), px_per_mm),
            "by_material": {m: location_summary(np.concatenate(v), px_per_mm) for m, v in sorted(loc_by_material.items())},
        },
        "per_session": per_session,
        "not_measured": not_measured,
    }
