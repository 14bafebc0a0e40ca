"""Collision labels for every frame of the ingest table ``frames.parquet``.

The labels table (docs/architecture.md, docs/labels.md) has one row per frame:
``session_id, frame_index, t_ns, collision, valid, n_components,
contact_x_px, contact_y_px, cm_area_px`` and, for alignment and later
localisation, ``cm_only_area_px, cm_cx_px, cm_cy_px, tip_x_px, tip_y_px``
and ``contact_s_mm``: the contact point's arc length along the CM from its
base (``vision.arclength``; NaN without a contact).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np
import pandas as pd

from contactguard.errors import RecordingError
from contactguard.vision.config import VisionConfig
from contactguard.vision.segment import INVALID, FrameLabel, Segmenter, decode_grey

FRAME_INPUT_COLUMNS = ("session_id", "t_ns", "frame_index", "data")
LABEL_COLUMNS = (
    "session_id", "frame_index", "t_ns", "collision", "valid", "n_components",
    "contact_x_px", "contact_y_px", "cm_area_px",
    "cm_only_area_px", "cm_cx_px", "cm_cy_px", "tip_x_px", "tip_y_px", "contact_s_mm",
)
_FLOAT_FIELDS = ("contact_x_px", "contact_y_px", "cm_cx_px", "cm_cy_px", "tip_x_px", "tip_y_px")


def check_frame_columns(columns: Iterable[str], source: str | os.PathLike[str]) -> None:
    missing = [c for c in FRAME_INPUT_COLUMNS if c not in set(columns)]
    if missing:
        raise RecordingError(
            f"{source}: frames table lacks column(s) {', '.join(missing)}; "
            "expected session_id, t_ns, frame_index, data (see docs/architecture.md); re-run ingest"
        )


def iter_frame_batches(path: str | os.PathLike[str], batch_rows: int = 1024) -> tuple[int, Iterator[pd.DataFrame]]:
    """``(n_rows, batches)`` of ``frames.parquet``, streamed so that images never all sit in memory."""
    import pyarrow.parquet as pq

    p = Path(path)
    if not p.exists():
        raise RecordingError(f"{p}: not found; run 'contactguard stage ingest' first")
    try:
        pf = pq.ParquetFile(p)
    except Exception as err:  # pyarrow raises several types for a broken file
        raise RecordingError(f"{p}: not a readable Parquet file ({err.__class__.__name__}); re-run ingest") from None
    check_frame_columns(pf.schema_arrow.names, p)

    def batches() -> Iterator[pd.DataFrame]:
        for batch in pf.iter_batches(batch_size=batch_rows, columns=list(FRAME_INPUT_COLUMNS)):
            yield batch.to_pandas()

    return pf.metadata.num_rows, batches()


def _label_batch(seg: Segmenter, batch: pd.DataFrame, skip_undecodable: bool, source: str) -> list[FrameLabel]:
    rows: list[FrameLabel] = []
    for s, i, data in zip(batch["session_id"].to_numpy(), batch["frame_index"].to_numpy(), batch["data"].to_numpy()):
        grey = decode_grey(data) if isinstance(data, bytes | bytearray | memoryview) else None
        if grey is None:
            if not skip_undecodable:
                raise RecordingError(
                    f"{source}: session {s} frame {i}: the image cannot be decoded as PNG or JPEG; "
                    "re-run ingest, or set vision.skip_undecodable=true to label it invalid"
                )
            rows.append(INVALID)
        else:
            rows.append(seg.label(grey))
    return rows


# one segmenter per worker process, built once by the pool's initializer
_WORKER: tuple[Segmenter, bool, str] | None = None


def _init_worker(cfg: VisionConfig, source: str) -> None:
    import cv2

    global _WORKER
    cv2.setNumThreads(1)  # one core per worker
    _WORKER = (Segmenter.from_config(cfg), cfg.skip_undecodable, source)


def _label_in_worker(batch: pd.DataFrame) -> list[FrameLabel]:
    assert _WORKER is not None
    return _label_batch(_WORKER[0], batch, _WORKER[1], _WORKER[2])


def _labelled(batches: Iterable[pd.DataFrame], cfg: VisionConfig, workers: int, source: str) -> Iterator[tuple[pd.DataFrame, list[FrameLabel]]]:
    """Each batch with its labels, in order: here, or in ``workers`` processes
    with at most two batches each in flight (images never all in memory)."""
    if workers <= 1:
        seg = Segmenter.from_config(cfg)
        for batch in batches:
            yield batch, _label_batch(seg, batch, cfg.skip_undecodable, source)
        return
    import multiprocessing
    from collections import deque
    from concurrent.futures import ProcessPoolExecutor

    # spawn, not fork: a forked child of a process whose OpenCV thread pool
    # has run can deadlock in its first cv2 call
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(cfg, source)) as pool:
        pending: deque = deque()
        for batch in batches:
            pending.append((batch, pool.submit(_label_in_worker, batch.drop(columns=["t_ns"]))))
            if len(pending) >= 2 * workers:
                done, future = pending.popleft()
                yield done, future.result()
        while pending:
            done, future = pending.popleft()
            yield done, future.result()


def label_frames(
    frames: pd.DataFrame | Iterable[pd.DataFrame],
    cfg: VisionConfig,
    *,
    total: int | None = None,
    progress: bool | None = None,
    source: str = "frames",
    workers: int = 1,
) -> pd.DataFrame:
    """Label every frame; ``frames`` is one table or an iterable of batches of it.

    ``progress=None`` shows a bar only on a terminal. Raises RecordingError
    naming the session and frame when an image cannot be decoded (unless
    ``cfg.skip_undecodable``, which labels it invalid). ``workers`` > 1 labels
    the batches in that many processes, one core each; the labels are the same.
    """
    batches: Iterable[pd.DataFrame]
    if isinstance(frames, pd.DataFrame):
        check_frame_columns(frames.columns, source)
        batches, total = [frames], len(frames)
    else:
        batches = frames
    sids: list[np.ndarray] = []
    idxs: list[np.ndarray] = []
    tns: list[np.ndarray] = []
    rows: list[FrameLabel] = []
    show = sys.stderr.isatty() if progress is None else progress
    from rich.progress import Progress

    with Progress(disable=not show, transient=False) as bar:
        task = bar.add_task("labelling frames", total=total)
        for batch, labels in _labelled(batches, cfg, workers, source):
            rows += labels
            sids.append(batch["session_id"].to_numpy())
            idxs.append(batch["frame_index"].to_numpy())
            tns.append(batch["t_ns"].to_numpy())
            bar.advance(task, len(batch))
    return _to_table(sids, idxs, tns, rows, cfg.px_per_mm)


def _to_table(
    sids: list[np.ndarray], idxs: list[np.ndarray], tns: list[np.ndarray], rows: list[FrameLabel], px_per_mm: float
) -> pd.DataFrame:
    def cat(parts: list[np.ndarray], dtype: object) -> np.ndarray:
        return np.concatenate(parts).astype(dtype) if parts else np.empty(0, dtype)  # type: ignore[call-overload]

    out = pd.DataFrame(
        {
            "session_id": cat(sids, object).astype(str),
            "frame_index": cat(idxs, np.int64),
            "t_ns": cat(tns, np.int64),
            "collision": np.fromiter((r.collision for r in rows), np.int8, len(rows)),
            "valid": np.fromiter((r.valid for r in rows), bool, len(rows)),
            "n_components": np.fromiter((r.n_components for r in rows), np.int32, len(rows)),
            "cm_area_px": np.fromiter((r.cm_area_px for r in rows), np.int64, len(rows)),
            "cm_only_area_px": np.fromiter((r.cm_only_area_px for r in rows), np.int64, len(rows)),
        }
    )
    for name in _FLOAT_FIELDS:
        out[name] = np.fromiter((getattr(r, name) for r in rows), np.float64, len(rows))
    out["contact_s_mm"] = np.fromiter((r.contact_s_px for r in rows), np.float64, len(rows)) / px_per_mm
    out = out[list(LABEL_COLUMNS)]
    return out.sort_values(["session_id", "t_ns", "frame_index"], kind="stable").reset_index(drop=True)
