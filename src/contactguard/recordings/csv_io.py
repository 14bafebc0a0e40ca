"""Sessions as CSV folders (``docs/architecture.md``, "CSV session folders")::

    <session_id>/meta.json            SessionMeta.to_dict() (optional with a manifest row)
    <session_id>/fbg.csv              t_ns, f0_n0, ... (empty or NaN = lost peak)
    <session_id>/motors.csv           t_ns, position_<m>_m..., tension_<m>_n...   (optional)
    <session_id>/ground_truth.csv     simulated sessions only                     (optional)
    <session_id>/camera/frames.csv    t_ns, frame_index, file                     (optional)
    <session_id>/camera/<file>        PNG or JPEG

Times are integer nanoseconds; floats are written with full precision, so a
session read back equals the one written.
"""

from __future__ import annotations

import json
import re
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from contactguard.io import atomic_path
from contactguard.recordings.issues import Issue, IssueLog
from contactguard.recordings.reading import ReadOptions, finish_session, settle_meta
from contactguard.recordings.session import GROUND_TRUTH_COLUMNS, Session, motor_columns

FBG_FILE = "fbg.csv"
META_FILE = "meta.json"
MOTORS_FILE = "motors.csv"
GROUND_TRUTH_FILE = "ground_truth.csv"
CAMERA_DIR = "camera"
FRAMES_FILE = "camera/frames.csv"
FRAME_COLUMNS_CSV = ("t_ns", "frame_index", "file")

_INTEGER = re.compile(r"^\s*[+-]?\d+\s*$")
_LOST = {"", "nan", "NaN", "NAN", "null", "NULL", "None"}
_EXT = {"png": ".png", "jpeg": ".jpg"}


def write_session(session: Session, folder: Path) -> None:
    """Write ``session`` as a CSV session folder at ``folder``, atomically."""
    folder = Path(folder)
    with atomic_path(folder) as tmp:
        tmp.mkdir()
        (tmp / META_FILE).write_text(json.dumps(session.meta.to_dict(), indent=2) + "\n")
        session.fbg[["t_ns", *session.meta.channel_names]].to_csv(tmp / FBG_FILE, index=False, na_rep="")
        if not session.motors.empty:
            session.motors[motor_columns(list(session.meta.motor_names))].to_csv(tmp / MOTORS_FILE, index=False, na_rep="")
        if session.ground_truth is not None and not session.ground_truth.empty:
            session.ground_truth[list(GROUND_TRUTH_COLUMNS)].to_csv(tmp / GROUND_TRUTH_FILE, index=False, na_rep="")
        if not session.frames.empty:
            cam = tmp / CAMERA_DIR
            cam.mkdir()
            names = []
            for idx, enc, data in zip(session.frames["frame_index"], session.frames["encoding"], session.frames["data"], strict=True):
                name = f"{int(idx):06d}{_EXT.get(str(enc), '.' + str(enc))}"
                (cam / name).write_bytes(bytes(data))
                names.append(name)
            pd.DataFrame(
                {"t_ns": session.frames["t_ns"], "frame_index": session.frames["frame_index"], "file": names}
            ).to_csv(tmp / FRAMES_FILE, index=False)


def is_session_folder(folder: Path) -> bool:
    return (Path(folder) / FBG_FILE).is_file()


def _header(path: Path, log: IssueLog, record: str) -> list[str]:
    try:
        cols = pd.read_csv(path, nrows=0).columns
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise log.refuse(record, f"not a readable CSV ({err.__class__.__name__}: {str(err).splitlines()[0][:80]})") from None
    return [str(c).strip() for c in cols]


def _check_columns(
    header: list[str], wanted: Sequence[str], log: IssueLog, record: str, declared_by: str
) -> None:
    missing = [c for c in wanted if c not in header]
    if missing:
        raise log.refuse(
            record,
            f"missing column(s) {', '.join(missing)} that {declared_by} declares; "
            "add them (empty cells for lost values) or correct the declaration",
        )
    dup = sorted({c for c in header if header.count(c) > 1})
    if dup:
        raise log.refuse(record, f"column(s) {', '.join(dup)} appear more than once")
    extra = [c for c in header if c not in wanted]
    if extra:
        log.repair("extra_columns", record, len(extra), f"column(s) {', '.join(extra)} not declared by {declared_by}; dropped")


def read_numeric_csv(
    path: Path,
    columns: Sequence[str],
    log: IssueLog,
    record: str,
    *,
    int_columns: Sequence[str] = ("t_ns",),
    declared_by: str,
) -> pd.DataFrame:
    """Read ``columns`` of a CSV: int64 for ``int_columns``, float64 for the rest.

    A row whose integer cell is missing or not an integer is dropped (counted);
    a non-numeric float cell is read as NaN (counted); an empty or ``nan``
    float cell is a lost value, NaN, not a repair.
    """
    header = _header(path, log, record)
    _check_columns(header, columns, log, record, declared_by)
    dtypes = {c: ("int64" if c in int_columns else "float64") for c in columns}
    try:  # the fast path: a clean file parses in one C pass
        with warnings.catch_warnings():
            # a missing integer cell warns on its way to the TypeError handled below
            warnings.simplefilter("ignore", RuntimeWarning)
            df = pd.read_csv(path, usecols=list(columns), dtype=dtypes, skipinitialspace=True)
        return df[list(columns)]
    except (ValueError, TypeError, OverflowError):  # a bad or missing cell: the careful path below
        pass
    raw = pd.read_csv(path, usecols=list(columns), dtype=str, keep_default_na=False, skipinitialspace=True)
    keep = np.ones(len(raw), dtype=bool)
    for c in int_columns:
        text = raw[c].astype(str)
        good = text.str.match(_INTEGER).to_numpy(dtype=bool)
        if not good.all():
            bad = np.flatnonzero(~good)
            n = int(bad.size)
            line = int(bad[0]) + 2  # 1-based, after the header
            kind = "bad_time" if c == "t_ns" else "non_numeric"
            log.repair(
                kind,
                f"{record} line {line}",
                n,
                f"{n} row(s) whose {c} is missing or not an integer (first: {text.iloc[bad[0]]!r}); rows dropped",
            )
            keep &= good
    out: dict[str, pd.Series] = {}
    for c in columns:
        text = raw[c].astype(str).str.strip()
        if c in int_columns:
            out[c] = pd.Series(np.where(keep, text, "0"), index=raw.index).astype("int64")
            continue
        lost = text.isin(_LOST).to_numpy(dtype=bool)
        values = pd.to_numeric(text.where(~lost, None), errors="coerce").astype("float64")
        bad = values.isna().to_numpy() & ~lost & keep
        if bad.any():
            first = int(np.flatnonzero(bad)[0])
            n = int(bad.sum())
            log.repair(
                "non_numeric",
                f"{record} line {first + 2}, column {c}",
                n,
                f"{n} non-numeric cell(s) in {c} (first: {text.iloc[first]!r}) read as NaN",
            )
        out[c] = values
    return pd.DataFrame(out).loc[keep].reset_index(drop=True)


def _read_meta(folder: Path, log: IssueLog) -> dict | None:
    path = folder / META_FILE
    if not path.is_file():
        return None
    try:
        meta = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise log.refuse(META_FILE, f"not valid JSON ({err.__class__.__name__}: {err}); fix or remove it") from None
    if not isinstance(meta, dict):
        raise log.refuse(META_FILE, "expected a JSON object")
    return meta


def _motor_names_from_header(header: list[str]) -> list[str]:
    return [c[len("position_") : -len("_m")] for c in header if c.startswith("position_") and c.endswith("_m")]


def _read_frames(folder: Path, log: IssueLog) -> pd.DataFrame | None:
    path = folder / FRAMES_FILE
    if not path.is_file():
        return None
    header = _header(path, log, FRAMES_FILE)
    _check_columns(header, FRAME_COLUMNS_CSV, log, FRAMES_FILE, "the CSV layout (t_ns, frame_index, file)")
    raw = pd.read_csv(path, usecols=list(FRAME_COLUMNS_CSV), dtype=str, keep_default_na=False, skipinitialspace=True)
    keep = np.ones(len(raw), dtype=bool)
    for c in ("t_ns", "frame_index"):
        good = raw[c].astype(str).str.match(_INTEGER).to_numpy(dtype=bool)
        if not good.all():
            bad = np.flatnonzero(~good)
            log.repair(
                "bad_time" if c == "t_ns" else "non_numeric",
                f"{FRAMES_FILE} line {int(bad[0]) + 2}",
                int(bad.size),
                f"{bad.size} row(s) whose {c} is missing or not an integer (first: {raw[c].iloc[bad[0]]!r}); rows dropped",
            )
            keep &= good
    raw = raw.loc[keep].reset_index(drop=True)
    camera = (folder / CAMERA_DIR).resolve()
    datas: list[bytes] = []
    missing: list[str] = []
    for name in raw["file"].astype(str):
        image = (camera / name.strip()).resolve()
        if image.parent != camera and camera not in image.parents:
            missing.append(name)
            datas.append(b"")
            continue
        try:
            datas.append(image.read_bytes())
        except OSError:
            missing.append(name)
            datas.append(b"")
    frames = pd.DataFrame(
        {
            "t_ns": raw["t_ns"].astype("int64"),
            "frame_index": raw["frame_index"].astype("int64"),
            "encoding": pd.Series([""] * len(raw), dtype="str"),
            "data": pd.Series(datas, dtype="object"),
        }
    )
    if missing:
        shown = ", ".join(missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
        log.repair("unreadable_image", FRAMES_FILE, len(missing), f"{len(missing)} image file(s) missing or unreadable ({shown}); frames dropped")
        frames = frames.loc[[len(d) > 0 for d in datas]].reset_index(drop=True)
    return frames


def read_session(
    folder: Path, strict: bool = False, *, options: ReadOptions | None = None
) -> tuple[Session, list[Issue]]:
    """Read one CSV session folder; return it and what was repaired or noted.

    Raises :class:`~contactguard.errors.RecordingError` naming the folder, the
    file and line or column for what cannot be repaired (a missing column, no
    FBG samples, no role/material/placement_id) and, with ``strict``, for
    anything that would need a repair.
    """
    folder = Path(folder)
    options = options or ReadOptions()
    log = IssueLog(folder, strict)
    if not is_session_folder(folder):
        raise log.refuse(FBG_FILE, "not found; a CSV session folder holds fbg.csv (see docs/recordings.md)")
    found = _read_meta(folder, log)
    fbg_header = _header(folder / FBG_FILE, log, FBG_FILE)
    if "t_ns" not in fbg_header:
        raise log.refuse(f"{FBG_FILE} header", "no t_ns column (integer nanoseconds, device time)")
    if found and "channel_names" in found:
        channels = [str(c) for c in found["channel_names"]]
        declared = META_FILE
    else:
        channels = [c for c in fbg_header if c != "t_ns"]
        declared = f"{FBG_FILE}'s header"
    fbg = read_numeric_csv(folder / FBG_FILE, ["t_ns", *channels], log, FBG_FILE, declared_by=f"{declared} (channel_names)")

    motors = None
    motor_names: list[str] | None = None
    if (folder / MOTORS_FILE).is_file():
        header = _header(folder / MOTORS_FILE, log, MOTORS_FILE)
        if found and "motor_names" in found:
            motor_names = [str(m) for m in found["motor_names"]]
            declared = f"{META_FILE} (motor_names)"
        else:
            motor_names = _motor_names_from_header(header)
            declared = f"{MOTORS_FILE}'s position_<m>_m columns"
        motors = read_numeric_csv(folder / MOTORS_FILE, motor_columns(motor_names), log, MOTORS_FILE, declared_by=declared)

    gt = None
    if (folder / GROUND_TRUTH_FILE).is_file():
        gt = read_numeric_csv(
            folder / GROUND_TRUTH_FILE,
            list(GROUND_TRUTH_COLUMNS),
            log,
            GROUND_TRUTH_FILE,
            int_columns=("t_ns", "contact"),
            declared_by="the ground-truth layout",
        )

    frames = _read_frames(folder, log)
    meta = settle_meta(
        found,
        default_session_id=folder.name,
        fbg_t_ns=fbg["t_ns"],
        frames_t_ns=frames["t_ns"] if frames is not None else pd.Series([], dtype="int64"),
        motor_names=motor_names,
        channel_names=channels,
        options=options,
        log=log,
        meta_record=META_FILE if found is not None else f"{META_FILE} (absent)",
    )
    session = finish_session(
        meta,
        fbg,
        frames,
        motors,
        gt,
        options=options,
        log=log,
        records={"fbg": FBG_FILE, "frames": FRAMES_FILE, "motors": MOTORS_FILE, "ground_truth": GROUND_TRUTH_FILE},
    )
    return session, log.issues
