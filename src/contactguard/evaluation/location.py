"""Where and how hard: the location and force regressors on the unseen sessions.

Each model folder's ``model.onnx`` may carry a ``location`` output (mm from
the base) and a ``force`` output (N) beside the collision probability
(``training.regression``). Here, per obstacle kind and overall:

- location against the simulator's truth (``gt_s_mm``) on every sample the
  truth calls a contact, and against the vision label (``label_s_mm``) on
  every sample the camera does: median and p90 of |error| in mm and in % of
  the CM's length, each with a 95 % interval;
- force against the force label (``gt_force_n``) on true contacts above
  ``evaluate.location.force_min_n``: median |error| in N and median |error|
  in % of the true force, with 95 % intervals.

Samples 10 ms apart within one contact are not independent: the intervals are
percentile bootstraps over contact events (runs of the reference's contact),
resampled whole. ``error_by_arc_length`` bins the location error by the true
arc length (what the sensor cannot tell, and where), ``error_by_force`` by
the true force (a graze bends the nodes a few ppm: where noise and the cables'
share weigh most), and ``ground_truth_above_force_min`` is the location
against the truth on the true contacts the force's figures count (above
``force_min_n``), beside the one on every true contact.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from contactguard.evaluation.config import EvaluateConfig, IntervalsConfig
from contactguard.evaluation.intervals import LEVEL, SUFFIX


def _events(session: np.ndarray, inside: np.ndarray) -> np.ndarray:
    """An event id per row: runs of ``inside`` within a session (-1 outside)."""
    ids = np.full(len(inside), -1, np.int64)
    start = inside & ~np.r_[False, inside[:-1]] | inside & np.r_[True, session[1:] != session[:-1]]
    run = np.cumsum(start)
    ids[inside] = run[inside] - 1
    return ids


def _event_bootstrap(values: np.ndarray, events: np.ndarray, q: float, cfg: IntervalsConfig) -> list[float] | None:
    """Percentile-bootstrap interval of the ``q``-th percentile of ``values``,
    resampling whole events.

    A draw is every sample of each picked event, as often as it was picked;
    its percentile is read off the samples sorted once, each counted as often
    as its event was drawn (:func:`multiset_percentile`: ``np.percentile`` of
    the concatenated draw to the bit, without building it)."""
    uniq, inv = np.unique(events, return_inverse=True)
    if uniq.size < 2:
        return None
    v = np.asarray(values, np.float64)
    order = np.argsort(v, kind="stable")
    sorted_v, sorted_event = v[order], inv[order]
    rng = np.random.default_rng(cfg.seed)
    n_resamples = min(cfg.n_resamples, 1000)  # kept from when each draw was concatenated: the same draws
    stats = np.empty(n_resamples)
    for b in range(n_resamples):
        pick = rng.integers(0, uniq.size, uniq.size)
        counts = np.bincount(pick, minlength=uniq.size)
        stats[b] = multiset_percentile(sorted_v, np.cumsum(counts[sorted_event]), q)
    alpha = 1 - LEVEL
    lo, hi = np.percentile(stats, [100 * alpha / 2, 100 * (1 - alpha / 2)])
    return [float(lo), float(hi)]


def multiset_percentile(sorted_values: np.ndarray, cumulative_counts: np.ndarray, q: float) -> float:
    """``np.percentile(x, q)`` (linear interpolation) of the multiset that holds
    ``sorted_values[i]`` as often as ``cumulative_counts`` grows at ``i``
    (values ascending, float64), computed as numpy computes it: the virtual
    index (n - 1)·q/100 between two order statistics, and numpy's lerp."""
    n = int(cumulative_counts[-1])
    virtual = (n - 1) * np.true_divide(q, 100)
    if virtual >= n - 1:
        return float(sorted_values[np.searchsorted(cumulative_counts, n - 1, side="right")])
    previous = np.floor(virtual)
    k = int(previous)
    a = sorted_values[np.searchsorted(cumulative_counts, k, side="right")]
    b = sorted_values[np.searchsorted(cumulative_counts, k + 1, side="right")]
    gamma = virtual - previous
    diff = b - a
    return float(b - diff * (1 - gamma) if gamma >= 0.5 else a + diff * gamma)


def _summary(err: np.ndarray, events: np.ndarray, cfg: IntervalsConfig, unit: str, scale: float | None = None) -> dict[str, Any]:
    a = np.abs(err)
    if a.size == 0:
        return {"n": 0}
    out: dict[str, Any] = {"n": int(a.size), "events": int(np.unique(events).size)}
    for name, q in (("median", 50.0), ("p90", 90.0)):
        key = f"{name}_abs_{unit}"
        out[key] = float(np.percentile(a, q))
        ci = _event_bootstrap(a, events, q, cfg)
        if ci is not None:
            out[key + SUFFIX] = ci
        if scale:
            out[f"{name}_abs_pct"] = 100.0 * out[key] / scale
            if ci is not None:
                out[f"{name}_abs_pct{SUFFIX}"] = [100.0 * c / scale for c in ci]
    out[f"mean_{unit}"] = float(np.mean(err))  # bias
    return out


def _by_kind(table: pd.DataFrame, err: np.ndarray, rows: np.ndarray, events: np.ndarray, cfg: IntervalsConfig, unit: str, scale: float | None) -> dict[str, Any]:
    kinds = table["material"].astype(str).to_numpy()[rows]
    block: dict[str, Any] = {"overall": _summary(err, events, cfg, unit, scale), "by_kind": {}}
    for kind in sorted(set(kinds)):
        m = kinds == kind
        block["by_kind"][kind] = _summary(err[m], events[m], cfg, unit, scale)
    return block


def _sorted(table: pd.DataFrame) -> pd.DataFrame:
    return table.sort_values(["session_id", "t_ns"], kind="stable").reset_index(drop=True)


def evaluate_targets(table: pd.DataFrame, values: dict[str, np.ndarray], cfg: EvaluateConfig) -> dict[str, Any]:
    """The ``location`` block of reports/metrics.json for one model.

    ``table``: the unseen samples sorted by session and time; ``values``: the
    model's outputs per row (``location`` mm, ``force`` N; those it has; NaN
    where the regressors lacked an input of their own, such as the motor
    state: those rows are left out and counted, ``samples_without_estimate``)."""
    lc = cfg.location
    out: dict[str, Any] = {"cm_length_mm": lc.cm_length_mm}
    sid = table["session_id"].astype(str).to_numpy()
    missing = int(sum((~np.isfinite(v)).sum() for v in values.values()))
    if missing:
        out["samples_without_estimate"] = missing
    if "location" in values:
        s = values["location"]
        for ref, column, contact in (("ground_truth", "gt_s_mm", table["gt_contact"].to_numpy() == 1), ("vision", "label_s_mm", table["label"].to_numpy() == 1)):
            if column not in table.columns:
                continue
            truth = table[column].to_numpy(np.float64)
            inside = contact & np.isfinite(truth) & np.isfinite(s)
            if not inside.any():
                continue
            rows = np.nonzero(inside)[0]
            ev = _events(sid, inside)[rows]
            out[ref] = _by_kind(table, s[rows] - truth[rows], rows, ev, cfg.intervals, "mm", lc.cm_length_mm)
            if ref == "ground_truth" and "gt_force_n" in table.columns:
                pressed = inside & (table["gt_force_n"].to_numpy(np.float64) > lc.force_min_n)
                if pressed.any():
                    rows = np.nonzero(pressed)[0]
                    ev = _events(sid, pressed)[rows]
                    block = _by_kind(table, s[rows] - truth[rows], rows, ev, cfg.intervals, "mm", lc.cm_length_mm)
                    out["ground_truth_above_force_min"] = block | {"force_min_n": lc.force_min_n}
    if "force" in values and "gt_force_n" in table.columns:
        f_true = table["gt_force_n"].to_numpy(np.float64)
        inside = (table["gt_contact"].to_numpy() == 1) & np.isfinite(f_true) & (f_true > lc.force_min_n) & np.isfinite(values["force"])
        if inside.any():
            rows = np.nonzero(inside)[0]
            ev = _events(sid, inside)[rows]
            err = values["force"][rows] - f_true[rows]
            block = _by_kind(table, err, rows, ev, cfg.intervals, "n", None)
            rel = _by_kind(table, 100.0 * err / f_true[rows], rows, ev, cfg.intervals, "pct", None)
            block["overall"]["relative"] = rel["overall"]
            for kind, b in rel["by_kind"].items():
                block["by_kind"][kind]["relative"] = b
            block["force_min_n"] = lc.force_min_n
            out["force"] = block
    return out


def error_by_arc_length(table: pd.DataFrame, s_mm: np.ndarray, bin_mm: float, cm_length_mm: float) -> list[dict[str, float]]:
    """|location error| against the true arc length, in bins of ``bin_mm``, on true contacts."""
    truth = table["gt_s_mm"].to_numpy(np.float64) if "gt_s_mm" in table.columns else np.full(len(table), np.nan)
    inside = (table["gt_contact"].to_numpy() == 1) & np.isfinite(truth) & np.isfinite(s_mm)
    err = np.abs(s_mm[inside] - truth[inside])
    s = truth[inside]
    edges = np.arange(0.0, cm_length_mm + bin_mm, bin_mm)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (s >= lo) & ((s < hi) | (hi >= cm_length_mm) & (s <= hi))
        if m.any():
            out.append({"s_lo_mm": float(lo), "s_hi_mm": float(hi), "n": int(m.sum()),
                        "median_abs_mm": float(np.median(err[m])), "p90_abs_mm": float(np.quantile(err[m], 0.9))})
    return out


def error_by_force(table: pd.DataFrame, s_mm: np.ndarray, edges_n: list[float]) -> list[dict[str, float]]:
    """|location error| against the truth on true contacts, in bins of the true
    force between ``edges_n`` (N; the last bin open above, its ``force_hi_n``
    None); [] without a force label."""
    if "gt_force_n" not in table.columns or "gt_s_mm" not in table.columns:
        return []
    truth, force = table["gt_s_mm"].to_numpy(np.float64), table["gt_force_n"].to_numpy(np.float64)
    inside = (table["gt_contact"].to_numpy() == 1) & np.isfinite(truth) & np.isfinite(force) & np.isfinite(s_mm)
    err, f = np.abs(s_mm[inside] - truth[inside]), force[inside]
    out = []
    for lo, hi in zip(edges_n, [*edges_n[1:], np.inf], strict=True):
        m = (f >= lo) & (f < hi)
        if m.any():
            out.append({"force_lo_n": float(lo), "force_hi_n": float(hi) if np.isfinite(hi) else None, "n": int(m.sum()), "share": float(m.mean()),
                        "median_abs_mm": float(np.median(err[m])), "p90_abs_mm": float(np.quantile(err[m], 0.9))})
    return out


def figure(library: str, table: pd.DataFrame, s_mm: np.ndarray, decision: np.ndarray, by_s: list[dict[str, float]], path: Any, cm_length_mm: float) -> Any:
    """Estimated against true location over time, one session of each kind (the
    one with most contact samples), the estimate drawn where the runner sends
    it (state collision); and below, the error by true arc length."""
    from matplotlib.figure import Figure

    kinds = sorted(table["material"].astype(str).unique())
    fig = Figure(figsize=(4.2 * max(len(kinds), 1), 6.4))
    axes = fig.subplots(2, max(len(kinds), 1), squeeze=False)
    contact = table["gt_contact"].to_numpy() == 1
    for ax, kind in zip(axes[0], kinds):
        m = table["material"].astype(str).to_numpy() == kind
        counts = table[m & contact].groupby("session_id").size()
        if counts.empty:
            ax.set_title(f"{kind}: no contact")
            continue
        sid = str(counts.idxmax())
        rows = np.nonzero(table["session_id"].astype(str).to_numpy() == sid)[0]
        t = (table["t_ns"].to_numpy()[rows] - table["t_ns"].to_numpy()[rows][0]) / 1e9
        ax.plot(t, table["gt_s_mm"].to_numpy()[rows], color="k", lw=1.2, label="true")
        if "label_s_mm" in table.columns:
            ax.plot(t, table["label_s_mm"].to_numpy()[rows], color="tab:green", lw=0.8, ls="--", label="vision")
        est = np.where(decision[rows] > 0, s_mm[rows], np.nan)
        ax.plot(t, est, color="tab:red", lw=0.8, label="estimate (state on)")
        ax.set_ylim(0, cm_length_mm * 1.05)
        ax.set_title(f"{kind}: {sid}", fontsize=8)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("arc length from base (mm)")
    axes[0][0].legend(fontsize=7, loc="lower left")
    bottom = fig.add_subplot(2, 1, 2)
    for ax in axes[1]:
        ax.remove()
    if by_s:
        mid = [(b["s_lo_mm"] + b["s_hi_mm"]) / 2 for b in by_s]
        bottom.bar(mid, [b["p90_abs_mm"] for b in by_s], width=0.8 * (by_s[0]["s_hi_mm"] - by_s[0]["s_lo_mm"]), color="tab:orange", alpha=0.5, label="p90")
        bottom.bar(mid, [b["median_abs_mm"] for b in by_s], width=0.5 * (by_s[0]["s_hi_mm"] - by_s[0]["s_lo_mm"]), color="tab:blue", label="median")
        for b, x in zip(by_s, mid):
            bottom.annotate(str(b["n"]), (x, b["p90_abs_mm"]), fontsize=6, ha="center", va="bottom")
    bottom.axhline(0.7, color="tab:blue", ls=":", lw=0.8)
    bottom.axhline(2.0, color="tab:orange", ls=":", lw=0.8)
    bottom.set_xlim(0, cm_length_mm)
    bottom.set_xlabel("true contact arc length from base (mm); bars: samples per bin")
    bottom.set_ylabel("|location error| (mm)")
    bottom.legend(fontsize=7)
    fig.suptitle(f"{library}: contact location on the unseen sessions (goals: median 0.7 mm, p90 2 mm)", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path
