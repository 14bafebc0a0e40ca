"""Every session of a source into one set of Parquet tables (``docs/architecture.md``,
"Ingest tables"), whatever the recording format.

Sessions are read one at a time and appended to the tables as row groups, so
memory holds one session, not the dataset. The caller stages the output
folder (:func:`contactguard.io.atomic_path`): a refusal anywhere leaves the
previous tables as they were.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from contactguard import paths
from contactguard.errors import ConfigError, RecordingError
from contactguard.recordings import csv_io, mcap_io
from contactguard.recordings.config import SourceConfig
from contactguard.recordings.issues import CONFIGURED_REPAIRS, Issue
from contactguard.recordings.manifest import read_manifest
from contactguard.recordings.reading import ReadOptions
from contactguard.recordings.session import GROUND_TRUTH_COLUMNS, Session, motor_columns

log = logging.getLogger("contactguard.recordings")

TABLE_FILES = {
    "sessions": paths.SESSIONS.name,
    "fbg": paths.FBG.name,
    "frames": paths.FRAMES.name,
    "motors": paths.MOTORS.name,
    "ground_truth": paths.GROUND_TRUTH.name,
}

SESSIONS_SCHEMA = pa.schema(
    [
        ("session_id", pa.string()),
        ("role", pa.string()),
        ("material", pa.string()),
        ("placement_id", pa.string()),
        ("seed", pa.int64()),
        ("source_format", pa.string()),
        ("source_path", pa.string()),
        ("n_fbg", pa.int64()),
        ("n_frames", pa.int64()),
        ("has_camera", pa.bool_()),
        ("channel_names", pa.string()),
        ("meta_json", pa.string()),
    ]
)
FRAMES_SCHEMA = pa.schema(
    [
        ("session_id", pa.string()),
        ("t_ns", pa.int64()),
        ("frame_index", pa.int64()),
        ("encoding", pa.string()),
        ("data", pa.binary()),
    ]
)
GROUND_TRUTH_SCHEMA = pa.schema(
    [("session_id", pa.string()), ("t_ns", pa.int64()), ("contact", pa.int8())]
    + [(c, pa.float64()) for c in GROUND_TRUTH_COLUMNS[2:]]
)


def fbg_schema(channel_names: list[str]) -> pa.Schema:
    return pa.schema([("session_id", pa.string()), ("t_ns", pa.int64())] + [(c, pa.float64()) for c in channel_names])


def motors_schema(motor_names: list[str]) -> pa.Schema:
    cols = motor_columns(motor_names)
    return pa.schema([("session_id", pa.string()), ("t_ns", pa.int64())] + [(c, pa.float64()) for c in cols[1:]])


@dataclass(frozen=True)
class Recording:
    """One MCAP file or CSV session folder; ``key`` is its path under the source root."""

    path: Path
    format: str  # "mcap" | "csv"
    key: str

    def size_bytes(self) -> int:
        if self.format == "mcap":
            return self.path.stat().st_size
        return sum(p.stat().st_size for p in self.path.rglob("*") if p.is_file())


def source_root(source: SourceConfig) -> Path:
    """The folder a source reads: the simulate stage's output for ``kind: sim``."""
    if source.kind == "sim":
        if Path(source.path) != paths.RAW_SIM:
            raise ConfigError(
                f"source.path: {source.path!r} with source.kind=sim; the simulator writes {paths.RAW_SIM}, "
                "so use source=folder for another folder"
            )
        return paths.RAW_SIM
    return Path(source.path)


def discover(root: Path, manifest_name: str = "manifest.csv") -> tuple[list[Recording], list[str]]:
    """The recordings under ``root`` (sorted by key) and the other files found there.

    A folder holding ``fbg.csv`` is a CSV session (not searched further); a
    file ending ``.mcap`` is an MCAP session. Hidden files and folders are skipped.
    """
    recordings: list[Recording] = []
    ignored: list[str] = []
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        dirnames[:] = sorted(d for d in dirnames if not d.startswith("."))
        if here != root and csv_io.is_session_folder(here):
            recordings.append(Recording(here, "csv", here.relative_to(root).as_posix()))
            dirnames[:] = []
            continue
        if here == root and csv_io.is_session_folder(here):
            raise RecordingError(
                f"{root}: holds fbg.csv itself; put each CSV session in its own folder under the source folder"
            )
        for name in sorted(filenames):
            if name.startswith("."):
                continue
            p = here / name
            if name.lower().endswith(".mcap"):
                recordings.append(Recording(p, "mcap", p.relative_to(root).as_posix()))
            elif not (here == root and name == manifest_name):
                ignored.append(p.relative_to(root).as_posix())
    recordings.sort(key=lambda r: r.key)
    return recordings, ignored


def read_recording(rec: Recording, source: SourceConfig, overrides: dict[str, str] | None = None) -> tuple[Session, list[Issue]]:
    options = ReadOptions(
        channel_names=tuple(source.channel_names),
        fill_nan_max_samples=source.fill_nan_max_samples,
        verify_images=source.verify_images,
        overrides=overrides or {},
    )
    if rec.format == "mcap":
        return mcap_io.read_session(rec.path, source.topics, source.strict, options=options)
    return csv_io.read_session(rec.path, source.strict, options=options)


def _compression(schema: pa.Schema) -> dict[str, str]:
    """zstd, but not for image bytes: PNG and JPEG are compressed already (it cost a third of ingest)."""
    return {f.name: ("none" if pa.types.is_binary(f.type) else "zstd") for f in schema}


class _Tables:
    """The five Parquet writers, opened on the first session that fixes their columns."""

    def __init__(self, out_dir: Path, stack: ExitStack) -> None:
        self.out_dir = out_dir
        self.stack = stack
        self.writers: dict[str, pq.ParquetWriter] = {}
        self.schemas: dict[str, pa.Schema] = {}
        self.rows: Counter[str] = Counter()

    def append(self, name: str, df: pd.DataFrame, schema: pa.Schema) -> None:
        if name not in self.writers:
            self.schemas[name] = schema
            writer = pq.ParquetWriter(self.out_dir / TABLE_FILES[name], schema, compression=_compression(schema))
            self.writers[name] = self.stack.enter_context(writer)
        if df.empty:
            return
        table = pa.Table.from_pandas(df, schema=self.schemas[name], preserve_index=False)
        self.writers[name].write_table(table)
        self.rows[name] += len(df)

    def close_empty(self, schemas: dict[str, pa.Schema]) -> None:
        """Write an empty table for every one never opened, so all five always exist."""
        for name, schema in schemas.items():
            if name not in self.writers:
                pq.write_table(schema.empty_table(), self.out_dir / TABLE_FILES[name], compression=_compression(schema))


def _with_session(df: pd.DataFrame, session_id: str) -> pd.DataFrame:
    out = df.copy()
    out.insert(0, "session_id", pd.Series([session_id] * len(df), dtype="str", index=df.index))
    return out


@contextmanager
def _progress(total: int, enabled: bool) -> Iterator[Any]:
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    console = Console(stderr=True)
    with Progress(
        TextColumn("ingest"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=console,
        disable=not (enabled and console.is_terminal),
        transient=False,
    ) as progress:
        task = progress.add_task("", total=total)
        yield lambda desc: progress.update(task, advance=1, description=desc)


def repair_summary(report: dict[str, Any]) -> list[str]:
    """One line per kind of routine repair (``CONFIGURED_REPAIRS``: short runs of
    lost peaks held) over every session of an ingest ``report``; the per-session
    entries stay in ``report["repairs"]``. Other repairs are warned about one by
    one as they are found."""
    lines = []
    for kind in CONFIGURED_REPAIRS:
        entries = [r for r in report["repairs"] if r["kind"] == kind]
        if not entries:
            continue
        n = sum(int(r["count"]) for r in entries)
        files = len({r["file"] for r in entries})
        if kind == "nan_filled":
            lines.append(
                f"held {n} lost FBG peak(s) at the last valid value in {files} of {report['n_sessions']} session(s) "
                f"(runs of at most {report['source']['fill_nan_max_samples']} samples, source.fill_nan_max_samples; "
                "per session under 'repairs' in the ingest report)"
            )
        else:
            lines.append(f"repaired {kind} {n} time(s) in {files} session(s)")
    return lines


def ingest(source: SourceConfig, out_dir: Path, *, root: Path | None = None, progress: bool = True) -> dict[str, Any]:
    """Read every session of ``source`` into Parquet tables under ``out_dir``.

    ``out_dir`` must be a new, staged folder. Returns the report
    (``reports/ingest.json``): counts, every repair and note, per-session rows.
    Raises :class:`RecordingError` on the first recording that is refused, on
    two sessions with one session_id, and on a mix of channel or motor layouts.
    """
    t_start = time.perf_counter()
    root = Path(root) if root is not None else source_root(source)
    if not root.is_dir():
        hint = "run the simulate stage first (dvc repro simulate)" if source.kind == "sim" else "put the recordings there or set source.path"
        raise RecordingError(f"{root}: source folder not found; {hint}")
    recordings, ignored = discover(root, source.manifest)
    if not recordings:
        raise RecordingError(f"{root}: no MCAP files (*.mcap) or CSV session folders (with fbg.csv) found")
    manifest = read_manifest(root / source.manifest, {r.key for r in recordings})

    out_dir.mkdir(parents=True, exist_ok=True)
    issues: list[Issue] = []
    session_rows: list[dict[str, Any]] = []
    seen: dict[str, Recording] = {}
    channel_layout: tuple[list[str], str] | None = None
    motor_layout: tuple[list[str], str] | None = None
    bytes_read = 0
    messages = 0
    with ExitStack() as stack:
        tables = _Tables(out_dir, stack)
        tick = stack.enter_context(_progress(len(recordings), progress))
        for rec in recordings:
            session, found = read_recording(rec, source, manifest.get(rec.key))
            for issue in found:
                if issue.action != "repaired":
                    continue
                if issue.kind in CONFIGURED_REPAIRS:
                    # lost peaks are ordinary data: one summary line for all
                    # sessions (repair_summary), the detail in the report
                    log.debug("repaired: %s", issue.line())
                else:
                    log.warning("repaired: %s", issue.line())
            issues.extend(found)
            meta = session.meta
            sid = meta.session_id
            if sid in seen:
                raise RecordingError(
                    f"{rec.path}: session_id {sid!r} is also that of {seen[sid].path}; "
                    "give one of them another session_id in manifest.csv"
                )
            seen[sid] = rec
            channels = list(meta.channel_names)
            if channel_layout is None:
                channel_layout = (channels, sid)
            elif channels != channel_layout[0]:
                raise RecordingError(
                    f"{rec.path}: session {sid!r} has FBG channels {channels} but session "
                    f"{channel_layout[1]!r} has {channel_layout[0]}; all sessions of one ingest must share "
                    "one channel layout, so ingest them from separate source folders"
                )
            tables.append("fbg", _with_session(session.fbg, sid), fbg_schema(channels))
            tables.append("frames", _with_session(session.frames, sid), FRAMES_SCHEMA)
            if not session.motors.empty:
                motors = list(meta.motor_names)
                if motor_layout is None:
                    motor_layout = (motors, sid)
                elif motors != motor_layout[0]:
                    raise RecordingError(
                        f"{rec.path}: session {sid!r} has motors {motors} but session {motor_layout[1]!r} "
                        f"has {motor_layout[0]}; all sessions must share one motor layout"
                    )
                tables.append("motors", _with_session(session.motors, sid), motors_schema(motors))
            if session.ground_truth is not None:
                tables.append("ground_truth", _with_session(session.ground_truth, sid), GROUND_TRUTH_SCHEMA)
            n_gt = 0 if session.ground_truth is None else len(session.ground_truth)
            messages += len(session.fbg) + len(session.frames) + len(session.motors) + n_gt
            size = rec.size_bytes()
            bytes_read += size
            session_rows.append(
                {
                    "session_id": sid,
                    "role": meta.role,
                    "material": meta.material,
                    "placement_id": meta.placement_id,
                    "seed": meta.seed,
                    "source_format": rec.format,
                    "source_path": str(rec.path),
                    "n_fbg": len(session.fbg),
                    "n_frames": len(session.frames),
                    "has_camera": not session.frames.empty,
                    "channel_names": json.dumps(channels),
                    "meta_json": json.dumps(meta.to_dict(), sort_keys=True, default=str),
                }
            )
            tick(sid)
        sessions = pd.DataFrame(session_rows)
        sessions = sessions.astype({c: "str" for c in ("session_id", "role", "material", "placement_id", "source_format", "source_path", "channel_names", "meta_json")})
        sessions["seed"] = sessions["seed"].astype("Int64")
        tables.append("sessions", sessions, SESSIONS_SCHEMA)
        assert channel_layout is not None
        tables.close_empty(
            {
                "fbg": fbg_schema(channel_layout[0]),
                "frames": FRAMES_SCHEMA,
                "motors": motors_schema([]),
                "ground_truth": GROUND_TRUTH_SCHEMA,
            }
        )
        rows = dict(tables.rows)

    elapsed = time.perf_counter() - t_start
    repairs = [i for i in issues if i.action == "repaired"]
    notes = [i for i in issues if i.action == "noted"]
    counts: Counter[str] = Counter()
    for i in repairs:
        counts[i.kind] += i.count
    formats = Counter(r.format for r in recordings)
    return {
        "source": {"kind": source.kind, "path": str(root), "strict": source.strict, "fill_nan_max_samples": source.fill_nan_max_samples},
        "n_sessions": len(session_rows),
        "n_mcap": formats.get("mcap", 0),
        "n_csv": formats.get("csv", 0),
        "n_fbg": rows.get("fbg", 0),
        "n_frames": rows.get("frames", 0),
        "n_motors": rows.get("motors", 0),
        "n_ground_truth": rows.get("ground_truth", 0),
        "sessions_without_camera": [r["session_id"] for r in session_rows if not r["has_camera"]],
        "channel_names": channel_layout[0],
        "n_repairs": len(repairs),
        "repair_counts": dict(sorted(counts.items())),
        "repairs": [i.to_dict() for i in repairs],
        "notes": [i.to_dict() for i in notes],
        "ignored_files": ignored[:100],
        "n_ignored_files": len(ignored),
        "bytes_read": bytes_read,
        "messages": messages,
        "elapsed_s": round(elapsed, 3),
        "mb_per_s": round(bytes_read / 1e6 / elapsed, 2) if elapsed > 0 else None,
        "messages_per_s": round(messages / elapsed, 1) if elapsed > 0 else None,
        "sessions": [
            {k: r[k] for k in ("session_id", "role", "material", "placement_id", "source_format", "source_path", "n_fbg", "n_frames", "has_camera")}
            for r in session_rows
        ],
    }
