"""Figures of the evaluation (PNG, for DVC plots and MLflow) and the ROC data
that DVC renders itself.

Figures are built on ``matplotlib.figure.Figure`` directly, not pyplot, so no
global state or GUI backend is touched.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from contactguard.evaluation.evaluate import ModelEvaluation
from contactguard.evaluation.intervals import interval

DPI = 110


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=DPI)
    return path


def timeline(ev: ModelEvaluation, path: Path) -> Path:
    """The paper's Fig. 4: collision probability over time against the vision
    label and the ground truth, one panel per unseen session, with the
    hysteresis decision shaded and its on/off thresholds drawn."""
    n = len(ev.traces)
    fig = Figure(figsize=(10, 1.9 * n + 0.6), layout="constrained")
    axes = fig.subplots(n, 1, squeeze=False)[:, 0]
    th = ev.thresholds
    for ax, tr in zip(axes, ev.traces, strict=True):
        t = (tr.t_ns - tr.t_ns[0]) / 1e9
        ax.fill_between(t, 0, tr.decision, step="post", color="tab:red", alpha=0.15, lw=0, label="decision (hysteresis)")
        ax.step(t, tr.label, where="post", color="black", lw=1.0, label="vision label")
        if tr.ground_truth is not None:
            gt = np.where(tr.ground_truth >= 0, tr.ground_truth, np.nan)
            ax.step(t, gt * 0.95, where="post", color="tab:green", lw=1.0, ls=":", label="ground truth (x0.95)")
        ax.plot(t, tr.probability, color="tab:blue", lw=0.8, label="P(collision)")
        ax.axhline(th.on, color="tab:red", lw=0.6, ls="--")
        ax.axhline(th.off, color="tab:orange", lw=0.6, ls="--")
        ax.set_ylim(-0.05, 1.05)
        ax.set_xlim(t[0], t[-1] if len(t) > 1 else t[0] + 1)
        ax.set_ylabel("P")
        ax.set_title(f"{tr.session_id} ({tr.material})", fontsize=9, loc="left")
    axes[-1].set_xlabel("time since session start (s)")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", fontsize=8, ncol=4, frameon=False)
    fig.suptitle(f"{ev.library}: unseen sessions (thresholds on {th.on:.2f}, off {th.off:.2f}, hold {th.min_hold_s:.2f} s)", fontsize=10)
    return _save(fig, path)


def roc_points(ev: ModelEvaluation, n_points: int) -> list[dict[str, float]]:
    """The ROC against the vision labels, thinned to about ``n_points`` rows (for DVC)."""
    from sklearn.metrics import roc_curve

    y = np.concatenate([tr.label for tr in ev.traces]).astype(int)
    p = np.concatenate([tr.probability for tr in ev.traces])
    ok = np.isfinite(p)
    y, p = y[ok], p[ok]
    if len(y) == 0 or y.min() == y.max():
        return []
    fpr, tpr, thr = roc_curve(y, p)
    keep = np.unique(np.linspace(0, len(fpr) - 1, min(n_points, len(fpr))).round().astype(int))
    thr = np.where(np.isfinite(thr), thr, 1.0)
    return [{"fpr": float(fpr[i]), "tpr": float(tpr[i]), "threshold": float(thr[i])} for i in keep]


def roc(evals: list[ModelEvaluation], curves: dict[str, list[dict[str, float]]], path: Path) -> Path:
    fig = Figure(figsize=(5.5, 5), layout="constrained")
    ax = fig.subplots()
    for ev in evals:
        pts = curves.get(ev.library) or []
        if not pts:
            continue
        auc = ev.metrics["overall"].get("roc_auc", float("nan"))
        ax.plot([q["fpr"] for q in pts], [q["tpr"] for q in pts], lw=1.2, label=f"{ev.library} (AUC {auc:.3f})")
    ax.plot([0, 1], [0, 1], color="grey", lw=0.6, ls="--")
    ax.set_xlabel("false positive rate")
    ax.set_ylabel("true positive rate")
    ax.set_title("ROC on unseen sessions (vision labels)", fontsize=10)
    ax.legend(loc="lower right", fontsize=8)
    return _save(fig, path)


def confusion(evals: list[ModelEvaluation], threshold: float, path: Path) -> Path:
    """Confusion matrices at ``threshold``, one panel per library, rows normalised."""
    fig = Figure(figsize=(3.2 * len(evals), 3.3), layout="constrained")
    axes = fig.subplots(1, len(evals), squeeze=False)[0]
    names = ["free", "collision"]
    for ax, ev in zip(axes, evals, strict=True):
        y = np.concatenate([tr.label for tr in ev.traces]).astype(int)
        p = np.concatenate([tr.probability for tr in ev.traces])
        pred = (p >= threshold).astype(int)
        counts = np.array([[np.sum((y == a) & (pred == b)) for b in (0, 1)] for a in (0, 1)])
        share = counts / np.maximum(counts.sum(axis=1, keepdims=True), 1)
        ax.imshow(share, vmin=0, vmax=1, cmap="Blues")
        for a in (0, 1):
            for b in (0, 1):
                ax.text(b, a, f"{share[a, b]:.1%}\n({counts[a, b]})", ha="center", va="center",
                        color="white" if share[a, b] > 0.6 else "black", fontsize=8)
        ax.set_xticks([0, 1], names)
        ax.set_yticks([0, 1], names)
        ax.set_xlabel("predicted")
        ax.set_title(ev.library, fontsize=9)
    axes[0].set_ylabel("vision label")
    fig.suptitle(f"Unseen sessions, P >= {threshold:g}", fontsize=10)
    return _save(fig, path)


PER_KIND_PANELS = (
    ("balanced_accuracy", "balanced accuracy"),
    ("false_alarms_per_min", "false alarms / min"),
    ("latency_median_ms", "median latency (ms)"),
)


def per_kind(evals: list[ModelEvaluation], path: Path) -> Path:
    """Grouped bars per obstacle kind and library, one panel per figure of merit, with 95 % intervals."""
    kinds = sorted({k for ev in evals for k in ev.metrics["by_kind"]})
    fig = Figure(figsize=(max(6, 1.6 * len(kinds) * len(PER_KIND_PANELS) / 1.5), 3.6), layout="constrained")
    axes = fig.subplots(1, len(PER_KIND_PANELS), squeeze=False)[0]
    width = 0.8 / max(len(evals), 1)
    x = np.arange(len(kinds))
    for ax, (key, title) in zip(axes, PER_KIND_PANELS, strict=True):
        for i, ev in enumerate(evals):
            blocks = [ev.metrics["by_kind"].get(k, {}) for k in kinds]
            vals = np.array([b.get(key, np.nan) for b in blocks], dtype=float)
            # the 95 % interval as an error bar (none where it was not measured)
            cis = np.array([interval(b, key) or [np.nan, np.nan] for b in blocks], dtype=float).reshape(-1, 2)
            yerr = np.clip(np.nan_to_num(np.stack([vals - cis[:, 0], cis[:, 1] - vals])), 0, None)
            ax.bar(x + (i - (len(evals) - 1) / 2) * width, vals, width, yerr=yerr, capsize=2, label=ev.library)
        ax.set_xticks(x, kinds, rotation=20)
        ax.set_title(title, fontsize=9)
    axes[0].set_ylim(0, 1.05)
    axes[1].set_ylim(bottom=0, top=max(1.0, axes[1].get_ylim()[1]))
    axes[0].legend(fontsize=7)
    fig.suptitle(
        "Unseen sessions by obstacle kind (balanced accuracy vs vision labels, events vs ground truth "
        "where recorded; bars: 95 % intervals)",
        fontsize=9,
    )
    return _save(fig, path)
