"""Where the slow detections come from: every offline contact's detection
latency, out of fold, with what held it back.

Offline sessions only (the unseen ones are never read). For one library and
its tuned configuration (``reports/tune/<library>.json``, as ``train`` uses
it) the out-of-fold probabilities (each row from a model that did not see its
placement, ``training.fit.out_of_fold_proba``) go through the hysteresis with
the thresholds ``train`` chose (``models/<library>/metadata.json``). For each
ground-truth contact event: its latency, the first sample at which the
probability reached ``on`` (what the model alone allows), whether the
hysteresis's hold was what kept it back (the state switched off less than
``min_hold_s`` before), the contact force 50 ms after the onset, the kind of
session, and then the same latencies with other ``on`` thresholds (0.3 to 0.95) and holds,
each with its out-of-fold false alarms per minute (against the vision labels,
as the threshold rule reads them).

Usage:
    nice -n 10 python analysis/latency_tail.py [--library sklearn_hist] [--out reports/analysis/latency_tail.json]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from contactguard import paths
from contactguard.config import load_params
from contactguard.decision import Thresholds, apply_hysteresis
from contactguard.evaluation.evaluate import session_kind
from contactguard.evaluation.metrics import contact_events, pool, stream_events
from contactguard.io import read_json, write_json_atomically
from contactguard.learners.base import Knobs
from contactguard.training.fit import out_of_fold_proba
from contactguard.tuning.data import load_offline


def per_event(table: pd.DataFrame, p: np.ndarray, th: Thresholds, cfg: Any) -> list[dict[str, Any]]:
    """One row per ground-truth contact event of every offline session."""
    out = []
    hold_ns = int(th.min_hold_s * 1e9)
    tol = int(cfg.match_tolerance_s * 1e9)
    for sid, rows in table.assign(_p=p).groupby("session_id", sort=True):
        rows = rows.sort_values("t_ns", kind="stable")
        t = rows["t_ns"].to_numpy(np.int64)
        pr = rows["_p"].to_numpy(np.float64)
        d = apply_hysteresis(pr, t, th).astype(bool)
        gt = rows["gt_contact"].to_numpy(np.int8)
        force = rows["gt_force_n"].to_numpy(np.float64) if "gt_force_n" in rows else np.full(len(t), np.nan)
        offs = np.flatnonzero(d[:-1] & ~d[1:]) + 1  # first sample after each switch off
        for ev in contact_events(gt, t, cfg):
            lo = np.searchsorted(t, ev.start_ns - tol, side="left")
            hi = np.searchsorted(t, ev.end_ns + tol, side="right")
            on = np.flatnonzero(d[lo:hi])
            hot = np.flatnonzero(pr[lo:hi] >= th.on)
            start = np.searchsorted(t, ev.start_ns)
            at50 = np.searchsorted(t, ev.start_ns + 50_000_000)
            before = offs[t[offs] <= ev.start_ns]
            since_off = (ev.start_ns - int(t[before[-1]])) / 1e6 if before.size else None
            out.append(
                {
                    "session": str(sid),
                    "kind": session_kind(str(rows["placement_id"].iloc[0])),
                    "start_s": round((ev.start_ns - int(t[0])) / 1e9, 2),
                    "duration_ms": round((ev.end_ns - ev.start_ns) / 1e6, 1),
                    "latency_ms": None if on.size == 0 else round((int(t[lo + on[0]]) - ev.start_ns) / 1e6, 1),
                    "first_p_above_on_ms": None if hot.size == 0 else round((int(t[lo + hot[0]]) - ev.start_ns) / 1e6, 1),
                    "ms_since_last_switch_off": since_off,
                    "hold_blocked": since_off is not None and since_off < th.min_hold_s * 1e3 and (on.size == 0 or hot.size == 0 or on[0] > hot[0]),
                    "force_at_50ms_n": None if at50 >= len(t) else round(float(force[at50]), 3),
                    "p_at_onset": round(float(pr[min(start, len(t) - 1)]), 3),
                    "p_max_first_100ms": round(float(pr[start : np.searchsorted(t, ev.start_ns + 100_000_000)].max(initial=0.0)), 3),
                }
            )
    return out


def sweep(table: pd.DataFrame, p: np.ndarray, ons: list[float], holds: list[float], gap: float, cfg: Any) -> list[dict[str, Any]]:
    """Latency against the ground truth and false alarms against the vision labels, per kind and pooled, for each (on, hold)."""
    rows = []
    groups = [(sid, r.sort_values("t_ns", kind="stable")) for sid, r in table.assign(_p=p).groupby("session_id", sort=True)]
    for on in ons:
        for hold in holds:
            th = Thresholds(on=on, off=round(max(0.05, on - gap), 4), min_hold_s=hold)
            truth, vision, worst = [], {}, 0.0
            for _, r in groups:
                t = r["t_ns"].to_numpy(np.int64)
                d = apply_hysteresis(r["_p"].to_numpy(np.float64), t, th)
                truth.append(stream_events(r["gt_contact"].to_numpy(np.int8), d, t, cfg))
                vision.setdefault(session_kind(str(r["placement_id"].iloc[0])), []).append(stream_events(r["label"].to_numpy(np.int8), d, t, cfg))
            worst = max(pool(v).get("false_alarms_per_min", 0.0) for v in vision.values())
            pt = pool(truth)
            rows.append(
                {
                    "on": on, "min_hold_s": hold,
                    "latency_median_ms": pt.get("latency_median_ms"), "latency_p95_ms": pt.get("latency_p95_ms"),
                    "missed": pt["n_missed"], "false_alarms_per_min_vision": round(pool([s for v in vision.values() for s in v]).get("false_alarms_per_min", 0.0), 3),
                    "worst_kind_false_alarms_per_min_vision": round(worst, 3),
                }
            )
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--library", default=None, help="default: the winner in reports/metrics.json")
    ap.add_argument("--out", type=Path, default=paths.REPORTS / "analysis" / "latency_tail.json")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    params = load_params()
    lib = args.library
    if lib is None:
        metrics = read_json(paths.REPORTS / "metrics.json")
        lib = next(k for k, v in metrics.items() if isinstance(v, dict) and v.get("winner"))
    report = read_json(paths.REPORTS / "tune" / f"{lib}.json")
    meta = read_json(paths.MODELS / lib / "metadata.json")
    th = Thresholds.from_dict(meta["thresholds"])
    data = load_offline(paths.PROCESSED / "offline.parquet")
    table = pd.read_parquet(paths.PROCESSED / "offline.parquet", columns=["session_id", "t_ns", "placement_id", "label", "gt_contact", "gt_force_n"])
    p = out_of_fold_proba(lib, Knobs.from_dict(report["chosen"]["params"]), data, params)
    cfg = params.evaluate.events
    events = per_event(table, p, th, cfg)
    lat = np.array([e["latency_ms"] for e in events if e["latency_ms"] is not None])
    slow = sorted((e for e in events if e["latency_ms"] is not None), key=lambda e: -e["latency_ms"])
    p95 = float(np.percentile(lat, 95))
    tail = [e for e in slow if e["latency_ms"] >= p95]
    by_kind = {
        k: {"n": int(len(v)), "median_ms": float(np.median(v)), "p95_ms": float(np.percentile(v, 95))}
        for k in sorted({e["kind"] for e in events})
        if (v := np.array([e["latency_ms"] for e in events if e["kind"] == k and e["latency_ms"] is not None])).size
    }
    out = {
        "library": lib,
        "thresholds": th.to_dict(),
        "n_events": len(events),
        "latency_median_ms": float(np.median(lat)),
        "latency_p95_ms": p95,
        "by_kind": by_kind,
        "tail": tail,
        "tail_hold_blocked": sum(e["hold_blocked"] for e in tail),
        "tail_model_late": sum(e["first_p_above_on_ms"] is not None and e["first_p_above_on_ms"] >= p95 for e in tail),
        "sweep": sweep(table, p, [0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95], [0.05, 0.1, 0.25], params.model.threshold_gap, cfg),
        "events": events,
        "seconds": round(time.perf_counter() - t0, 1),
    }
    write_json_atomically(out, args.out)
    print(f"{lib}: {len(events)} events, latency median {out['latency_median_ms']:.0f} ms, p95 {p95:.0f} ms; by kind {by_kind}")
    print(f"tail (>= p95): {len(tail)} events, hold blocked {out['tail_hold_blocked']}, model late {out['tail_model_late']}")
    for e in tail:
        print("  ", {k: e[k] for k in ("session", "kind", "latency_ms", "first_p_above_on_ms", "ms_since_last_switch_off", "force_at_50ms_n", "p_at_onset", "p_max_first_100ms")})
    for r in out["sweep"]:
        print("  ", r)
    print(f"wrote {args.out} ({out['seconds']} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
