"""The repairs both readers share, and the exact dtypes of the session tables.

Whatever the format, a table leaves a reader sorted by ``t_ns`` with unique
times, ``t_ns`` int64, values float64, and short runs of lost FBG peaks held
at the last valid value (a causal fill, which the online runner can do the
same way from one packet to the next).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence

import numpy as np
import pandas as pd

from contactguard.recordings.issues import IssueLog
from contactguard.recordings.session import FRAME_COLUMNS, GROUND_TRUTH_COLUMNS, motor_columns

# Magic numbers of the image formats a session may hold.
_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_JPEG_MAGIC = b"\xff\xd8\xff"


def empty_fbg(channel_names: Sequence[str]) -> pd.DataFrame:
    data: dict[str, pd.Series] = {"t_ns": pd.Series([], dtype="int64")}
    data |= {c: pd.Series([], dtype="float64") for c in channel_names}
    return pd.DataFrame(data)


def empty_frames() -> pd.DataFrame:
    return pd.DataFrame(
        {
            "t_ns": pd.Series([], dtype="int64"),
            "frame_index": pd.Series([], dtype="int64"),
            "encoding": pd.Series([], dtype="str"),
            "data": pd.Series([], dtype="object"),
        }
    )


def empty_motors(motor_names: Sequence[str]) -> pd.DataFrame:
    cols = motor_columns(list(motor_names))
    return pd.DataFrame({c: pd.Series([], dtype="int64" if c == "t_ns" else "float64") for c in cols})


def typed_frames(frames: pd.DataFrame) -> pd.DataFrame:
    out = pd.DataFrame(
        {
            "t_ns": frames["t_ns"].astype("int64"),
            "frame_index": frames["frame_index"].astype("int64"),
            "encoding": frames["encoding"].astype("str"),
            "data": frames["data"].astype("object"),
        }
    )
    return out[list(FRAME_COLUMNS)].reset_index(drop=True)


def typed_numeric(df: pd.DataFrame, columns: Sequence[str]) -> pd.DataFrame:
    """``t_ns`` int64 and every other named column float64 (``contact`` int8)."""
    out = {}
    for c in columns:
        if c == "t_ns":
            out[c] = df[c].astype("int64")
        elif c == "contact":
            out[c] = df[c].astype("int8")
        else:
            out[c] = df[c].astype("float64")
    return pd.DataFrame(out).reset_index(drop=True)


def typed_ground_truth(gt: pd.DataFrame) -> pd.DataFrame:
    return typed_numeric(gt, GROUND_TRUTH_COLUMNS)


def sort_unique_times(df: pd.DataFrame, log: IssueLog, record: str) -> pd.DataFrame:
    """Sort by ``t_ns`` (stable) and keep the first of rows with the same time."""
    if df.empty:
        return df
    t = df["t_ns"].to_numpy()
    backwards = int(np.count_nonzero(np.diff(t) < 0))
    if backwards:
        first = int(np.flatnonzero(np.diff(t) < 0)[0]) + 1
        df = df.sort_values("t_ns", kind="stable")
        log.repair(
            "reordered",
            record,
            backwards,
            f"{backwards} time step(s) go backwards (first at row {first}, t_ns={int(t[first])}); rows sorted by t_ns",
        )
    dup = df["t_ns"].duplicated(keep="first")
    n_dup = int(dup.sum())
    if n_dup:
        first_t = int(df.loc[dup, "t_ns"].iloc[0])
        df = df.loc[~dup]
        log.repair(
            "duplicate_time",
            record,
            n_dup,
            f"{n_dup} row(s) repeat an earlier t_ns (first t_ns={first_t}); the first row of each time kept",
        )
    return df.reset_index(drop=True)


def nan_runs(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Start indices and lengths of the runs of NaN in a 1-D array."""
    na = np.isnan(values)
    if not na.any():
        return np.empty(0, dtype=np.int64), np.empty(0, dtype=np.int64)
    padded = np.concatenate(([False], na, [False])).astype(np.int8)
    edges = np.diff(padded)
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return starts, ends - starts


def fill_short_nan_runs(
    fbg: pd.DataFrame, channel_names: Sequence[str], max_run: int, log: IssueLog, record: str
) -> pd.DataFrame:
    """Hold the last valid value through runs of at most ``max_run`` lost peaks.

    Longer runs, and runs at the very start (nothing to hold), stay NaN and are
    noted. ``max_run=0`` fills nothing.
    """
    filled_total = 0
    filled_runs = 0
    remaining: list[str] = []
    remaining_total = 0
    out = fbg.copy()
    for c in channel_names:
        values = out[c].to_numpy(dtype=np.float64, copy=True)
        starts, lengths = nan_runs(values)
        if starts.size == 0:
            continue
        fillable = (lengths <= max_run) & (starts > 0)
        if fillable.any():
            mask = np.zeros(values.size, dtype=bool)
            for s, n in zip(starts[fillable], lengths[fillable], strict=True):
                mask[s : s + n] = True
            held = pd.Series(values).ffill().to_numpy()
            values[mask] = held[mask]
            out[c] = values
            filled_total += int(lengths[fillable].sum())
            filled_runs += int(fillable.sum())
        rest = ~fillable
        if rest.any():
            n = int(lengths[rest].sum())
            remaining_total += n
            remaining.append(f"{c} ({int(rest.sum())} run(s), longest {int(lengths[rest].max())})")
    if filled_total:
        log.repair(
            "nan_filled",
            record,
            filled_total,
            f"{filled_total} lost peak(s) in {filled_runs} run(s) of at most {max_run} sample(s) "
            "held at the last valid value (source.fill_nan_max_samples)",
        )
    if remaining_total:
        log.note(
            "nan_remaining",
            record,
            remaining_total,
            f"{remaining_total} lost peak(s) left as NaN in runs longer than {max_run} "
            f"sample(s) or at the start: {', '.join(remaining)}",
        )
    return out


def image_format(data: bytes) -> str | None:
    """``"png"`` or ``"jpeg"`` from the magic number, else None."""
    if data.startswith(_PNG_MAGIC):
        return "png"
    if data.startswith(_JPEG_MAGIC):
        return "jpeg"
    return None


def _png_intact(data: bytes) -> bool:
    """Every chunk complete with a matching CRC, through IEND."""
    pos = len(_PNG_MAGIC)
    end = len(data)
    while pos + 12 <= end:
        (length,) = struct.unpack_from(">I", data, pos)
        body_end = pos + 8 + length
        if body_end + 4 > end:
            return False
        (crc,) = struct.unpack_from(">I", data, body_end)
        if zlib.crc32(data[pos + 4 : body_end]) != crc:
            return False
        if data[pos + 4 : pos + 8] == b"IEND":
            return True
        pos = body_end + 4
    return False


def image_intact(data: bytes) -> bool:
    """A cheap structural check: a PNG's chunk CRCs through IEND, a JPEG's start
    and end markers. Catches truncated and corrupted files without decoding."""
    fmt = image_format(data)
    if fmt == "png":
        return _png_intact(data)
    if fmt == "jpeg":
        return data.rstrip(b"\x00").endswith(b"\xff\xd9")
    return False


def image_decodes(data: bytes) -> bool:
    import cv2

    if not image_intact(data):
        return False
    img = cv2.imdecode(np.frombuffer(data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    return img is not None and img.size > 0


def drop_unreadable_images(frames: pd.DataFrame, verify: bool, log: IssueLog, record: str) -> pd.DataFrame:
    """Drop frames whose bytes are not an intact PNG or JPEG (:func:`image_intact`;
    a full decode as well when ``verify``).

    The ``encoding`` column is set from the magic number, which wins over a
    declared format or file extension.
    """
    if frames.empty:
        return frames
    datas = [bytes(d) if isinstance(d, bytes | bytearray) else b"" for d in frames["data"]]
    formats = [image_format(d) for d in datas]
    check = image_decodes if verify else image_intact
    ok = np.array([check(d) for d in datas], dtype=bool)
    bad = np.flatnonzero(~ok)
    if bad.size:
        shown = ", ".join(str(int(frames["frame_index"].iloc[i])) for i in bad[:5])
        more = f" and {bad.size - 5} more" if bad.size > 5 else ""
        log.repair(
            "unreadable_image",
            record,
            int(bad.size),
            f"{bad.size} frame(s) hold no decodable PNG/JPEG image (frame_index {shown}{more}); dropped",
        )
    out = frames.copy()
    out["encoding"] = pd.array(formats, dtype="str")
    return out.loc[ok].reset_index(drop=True)


def estimate_rate_hz(t_ns: pd.Series) -> float | None:
    """The sample rate from the median time step, None with fewer than two samples."""
    if len(t_ns) < 2:
        return None
    step = float(np.median(np.diff(t_ns.to_numpy(dtype=np.int64))))
    return None if step <= 0 else 1e9 / step
