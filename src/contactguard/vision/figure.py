"""The segmentation figure (like the paper's Fig. 1): clear frames above,
collision frames below, the segmentation drawn on each."""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from contactguard.vision.config import VisionConfig
from contactguard.vision.segment import Segmenter, decode_grey

CM_RGB = (0.15, 0.45, 1.0)
OBSTACLE_RGB = (1.0, 0.65, 0.0)
MERGED_RGB = (0.9, 0.1, 0.1)


def pick_frames(labels: pd.DataFrame, n: int) -> tuple[pd.DataFrame, pd.DataFrame]:
    """``n`` clear and ``n`` collision frames, spread over time, from the session with most of both."""
    valid = labels[labels["valid"]]
    if valid.empty:
        return valid, valid
    counts = valid.groupby("session_id")["collision"].agg(["sum", "count"])
    score = np.minimum(counts["sum"], counts["count"] - counts["sum"])
    sid = score.idxmax()
    s = valid[valid["session_id"] == sid]

    def spread(df: pd.DataFrame) -> pd.DataFrame:
        if len(df) <= n:
            return df
        return df.iloc[np.linspace(0, len(df) - 1, n).round().astype(int)]

    return spread(s[s["collision"] == 0]), spread(s[s["collision"] == 1])


def overlay(grey: np.ndarray, cfg: VisionConfig) -> tuple[np.ndarray, dict[str, object]]:
    """An RGB (float, 0..1) picture of the segmentation over the grey frame."""
    seg = Segmenter.from_config(cfg)
    _, labels, stats, _ = seg.components(grey)
    result = seg.label(grey)
    rgb = np.repeat(grey[..., None].astype(np.float32) / 255.0, 3, axis=2)
    cm = seg.cm_label(labels, stats)
    areas = stats[:, cv2.CC_STAT_AREA]
    colour = MERGED_RGB if result.collision else CM_RGB
    for lab in range(1, len(areas)):
        if areas[lab] < min(cfg.min_obstacle_area_px, cfg.min_cm_area_px):
            continue
        c = colour if lab == cm else OBSTACLE_RGB
        m = labels == lab
        rgb[m] = 0.45 * rgb[m] + 0.55 * np.asarray(c, np.float32)
    info: dict[str, object] = {"base": seg.base_px(grey.shape), "label": result}
    return rgb, info


def render(
    frames: pd.DataFrame, labels: pd.DataFrame, cfg: VisionConfig, path: str | os.PathLike[str]
) -> Path | None:
    """Draw the figure to ``path`` (PNG); ``frames`` must hold the picked frames' bytes. None if nothing to draw."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from contactguard.io import atomic_path

    clear, hit = pick_frames(labels, cfg.figure_frames)
    rows = [("no collision", clear), ("collision", hit)]
    ncols = max(len(clear), len(hit))
    if ncols == 0:
        return None
    data = {(str(s), int(i)): d for s, i, d in zip(frames["session_id"], frames["frame_index"], frames["data"])}
    fig, axes = plt.subplots(2, ncols, figsize=(2.6 * ncols, 5.4), squeeze=False)
    for r, (title, picked) in enumerate(rows):
        for c in range(ncols):
            ax = axes[r][c]
            ax.set_axis_off()
            if c >= len(picked):
                continue
            row = picked.iloc[c]
            grey = decode_grey(data[(str(row["session_id"]), int(row["frame_index"]))])
            if grey is None:
                continue
            rgb, info = overlay(grey, cfg)
            ax.imshow(rgb, interpolation="nearest")
            bx, by = info["base"]  # type: ignore[misc]
            ax.plot([bx], [by], marker="s", color="white", markersize=4)
            lab = info["label"]
            if lab.collision and np.isfinite(lab.contact_x_px):  # type: ignore[attr-defined]
                ax.plot([lab.contact_x_px], [lab.contact_y_px], marker="x", color="yellow", markersize=9, mew=2)  # type: ignore[attr-defined]
            ax.set_title(f"{title}\n{row['session_id']} #{int(row['frame_index'])}", fontsize=7)
    fig.suptitle("Vision labels: CM (blue), obstacle (orange), CM merged with obstacle (red), contact (x)", fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    return Path(path)
