"""Check the ``vision`` settings against one recording of a lab's own camera.

:func:`inspect_frames` labels every frame of a session as the ``label`` stage
would and says, one line each, what looks wrong with the result and which
setting to change; :func:`montage` draws sampled frames with their
segmentation and label, so the choice can be seen. ``contactguard vision
inspect`` runs both (docs/recordings.md, "Labelling your own camera").
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pandas as pd

from contactguard.vision.config import VisionConfig
from contactguard.vision.figure import overlay
from contactguard.vision.labels import label_frames
from contactguard.vision.segment import Segmenter, decode_grey

# more than this share of frames without a CM is "many invalid frames"
MAX_INVALID_SHARE = 0.05
# more than this share of a frame taken for objects: the background is
# (CM, obstacles and mount cover about a tenth of the simulator's frames)
MAX_FOREGROUND_SHARE = 0.5
# frames whose grey levels are sampled for the polarity and threshold hints
_HINT_FRAMES = 24


@dataclass
class Inspection:
    """What the settings make of one recording."""

    frames: int
    valid: int
    collision: int
    foreground_share: float  # mean share of a frame's pixels segmented as objects
    otsu_threshold: int | None  # the grey level Otsu's method puts between the two modes
    warnings: list[str] = field(default_factory=list)
    labels: pd.DataFrame = field(default_factory=pd.DataFrame, repr=False)

    def summary(self) -> str:
        return (
            f"{self.frames} frames: {self.valid} with the CM found, {self.collision} collision, "
            f"{self.valid - self.collision} clear, {self.frames - self.valid} invalid; "
            f"objects cover {100 * self.foreground_share:.0f} % of a frame"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "valid_frames": self.valid,
            "collision_frames": self.collision,
            "invalid_frames": self.frames - self.valid,
            "foreground_share": self.foreground_share,
            "otsu_threshold": self.otsu_threshold,
            "warnings": list(self.warnings),
        }


def _spread(n_total: int, n: int) -> np.ndarray:
    if n_total <= n:
        return np.arange(n_total)
    return np.unique(np.linspace(0, n_total - 1, n).round().astype(int))


def _grey_statistics(frames: pd.DataFrame, cfg: VisionConfig) -> tuple[float, int | None, float]:
    """Mean share of pixels taken for objects, Otsu's threshold and the grey
    level at the base, over up to ``_HINT_FRAMES`` frames spread in time."""
    seg = Segmenter.from_config(cfg)
    shares, greys, at_base = [], [], []
    for i in _spread(len(frames), _HINT_FRAMES):
        grey = decode_grey(frames["data"].iloc[i])
        if grey is None:
            continue
        shares.append(float(np.count_nonzero(seg.binary(grey))) / grey.size)
        greys.append(grey)
        bx, by = seg.base_px(grey.shape)
        at_base.append(float(grey[by, bx]))
    if not greys:
        return 0.0, None, float("nan")
    stacked = np.concatenate([g.reshape(-1) for g in greys])[None, :]
    otsu, _ = cv2.threshold(stacked, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    return float(np.mean(shares)), int(otsu), float(np.median(at_base))


def diagnose(n: int, valid: int, collision: int, foreground_share: float, otsu: int | None, base_grey: float, cfg: VisionConfig) -> list[str]:
    """The warnings, one line each, with the ``vision`` setting to change."""
    warnings: list[str] = []
    if n == 0:
        return ["the recording has no camera frames: nothing to label (it needs the camera topic or camera/frames.csv)"]
    other = "bright" if cfg.foreground == "dark" else "dark"
    thr_hint = f" (Otsu's grey level between the two modes of these frames: {otsu})" if otsu is not None else ""
    if foreground_share > MAX_FOREGROUND_SHARE:
        warnings.append(
            f"{100 * foreground_share:.0f} % of each frame is segmented as objects, so the background is taken for one: "
            f"if this camera shows the CM {other}er than the background, set vision.foreground={other}; "
            f"else move vision.threshold={cfg.threshold}{thr_hint}"
        )
    if valid == 0:
        warnings.append(
            f"the CM was found in no frame: no component of at least vision.min_cm_area_px={cfg.min_cm_area_px} px "
            f"lies within vision.base_search_px={cfg.base_search_px} of vision.base_px={list(cfg.base_px)} "
            f"(grey there: {base_grey:.0f}); set base_px to where the CM leaves its mount (the square in the montage), "
            "and check vision.foreground and vision.threshold"
        )
        return warnings
    invalid = n - valid
    if invalid > MAX_INVALID_SHARE * n:
        warnings.append(
            f"{invalid} of {n} frames ({100 * invalid / n:.0f} %) are invalid (no CM at vision.base_px={list(cfg.base_px)}): "
            f"check base_px against the montage, lower vision.min_cm_area_px={cfg.min_cm_area_px} if the CM is small "
            "in this image, or fix vision.threshold if the CM breaks up"
        )
    if collision == valid and valid > 1:
        warnings.append(
            f"every one of the {valid} valid frames is a collision: the CM's component holds a disc of "
            f"vision.obstacle_min_width_px={cfg.obstacle_min_width_px} px in every frame; if the CM is wider than that "
            f"in this image, raise it above the CM's width in pixels; if the background or the mount merges with the CM, "
            f"check vision.foreground={cfg.foreground}, vision.threshold={cfg.threshold} and vision.base_exclusion_px={cfg.base_exclusion_px}"
        )
    elif collision == 0:
        warnings.append(
            f"no frame is a collision: if the recording holds contacts, lower vision.obstacle_min_width_px="
            f"{cfg.obstacle_min_width_px} (it must stay above the CM's width in pixels), or check that obstacles "
            f"pass vision.threshold={cfg.threshold}{thr_hint} and vision.min_obstacle_area_px={cfg.min_obstacle_area_px}"
        )
    return warnings


def inspect_frames(frames: pd.DataFrame, cfg: VisionConfig, source: str = "recording") -> Inspection:
    """Label every frame (``t_ns, frame_index, data``; a ``session_id`` is
    added if missing) and diagnose the result."""
    if "session_id" not in frames.columns:
        frames = frames.assign(session_id=source)
    labels = label_frames(frames, cfg, progress=False, source=source) if len(frames) else pd.DataFrame(
        {"valid": pd.Series(dtype=bool), "collision": pd.Series(dtype="int8")}
    )
    n, valid, collision = len(labels), int(labels["valid"].sum()), int(labels["collision"].sum())
    share, otsu, base_grey = _grey_statistics(frames, cfg) if len(frames) else (0.0, None, float("nan"))
    warnings = diagnose(n, valid, collision, share, otsu, base_grey, cfg)
    return Inspection(n, valid, collision, share, otsu, warnings, labels)


def pick_montage(labels: pd.DataFrame, n: int) -> pd.DataFrame:
    """``n`` frames spread in time, half from the collision frames and half from
    the rest where both exist (so both kinds are seen), in time order."""
    order = labels.sort_values("t_ns", kind="stable")
    hit = order[order["collision"] == 1]
    rest = order[order["collision"] == 0]
    if hit.empty or rest.empty:
        return order.iloc[_spread(len(order), n)]
    n_hit = min(len(hit), max(1, n // 2))
    n_rest = min(len(rest), n - n_hit)
    n_hit = min(len(hit), n - n_rest)
    picked = pd.concat([hit.iloc[_spread(len(hit), n_hit)], rest.iloc[_spread(len(rest), n_rest)]])
    return picked.sort_values("t_ns", kind="stable")


def montage(
    frames: pd.DataFrame, inspection: Inspection, cfg: VisionConfig, path: str | os.PathLike[str], n: int, title: str
) -> Path | None:
    """Draw ``n`` sampled frames with their segmentation and label to ``path``
    (PNG, written atomically); None when there is no frame."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from contactguard.io import atomic_path

    picked = pick_montage(inspection.labels, n)
    if picked.empty:
        return None
    data = dict(zip(frames["frame_index"].astype(int), frames["data"]))
    ncols = min(4, len(picked))
    nrows = -(-len(picked) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(2.8 * ncols, 2.5 * nrows + 0.6), squeeze=False)
    for ax in axes.flat:
        ax.set_axis_off()
    for ax, (_, row) in zip(axes.flat, picked.iterrows()):
        grey = decode_grey(data[int(row["frame_index"])])
        if grey is None:
            continue
        rgb, info = overlay(grey, cfg)
        ax.imshow(rgb, interpolation="nearest")
        bx, by = info["base"]  # type: ignore[misc]
        ax.plot([bx], [by], marker="s", color="white", markeredgecolor="black", markersize=5)
        lab = info["label"]
        if lab.collision and np.isfinite(lab.contact_x_px):  # type: ignore[attr-defined]
            ax.plot([lab.contact_x_px], [lab.contact_y_px], marker="x", color="yellow", markersize=9, mew=2)  # type: ignore[attr-defined]
        verdict = "invalid (no CM)" if not row["valid"] else ("collision" if row["collision"] else "clear")
        ax.set_title(f"#{int(row['frame_index'])}: {verdict}", fontsize=8, color="red" if verdict == "collision" else "black")
    fig.suptitle(
        f"{title}\n{inspection.summary()}\nCM (blue), obstacle (orange), CM merged with obstacle (red), contact (x), base_px (square)",
        fontsize=8,
    )
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return Path(path)
