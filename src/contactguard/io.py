"""Atomic writes: a crash never leaves half a table behind, and an earlier
result stays intact until the new one is complete."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pandas as pd


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` on success.

    Works for files and for folders (write a whole folder under the yielded
    path). On an exception the temporary is removed and ``path`` is untouched.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    staged = tmp / target.name
    try:
        yield staged
        if target.is_dir() and not target.is_symlink():
            backup = target.with_name(f".{target.name}.old")
            if backup.exists():
                shutil.rmtree(backup)
            os.replace(target, backup)
            os.replace(staged, target)
            shutil.rmtree(backup)
        else:
            os.replace(staged, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_table_atomically(df: pd.DataFrame, path: str | os.PathLike[str]) -> Path:
    """Write ``df`` as Parquet at ``path`` atomically."""
    with atomic_path(path) as tmp:
        df.to_parquet(tmp, index=False)
    return Path(path)


def write_json_atomically(obj: Any, path: str | os.PathLike[str]) -> Path:
    """Write ``obj`` as indented JSON at ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n")
    return Path(path)


TIMING_KEYS = frozenset(
    {"wall_s", "solve_s", "render_s", "write_s", "elapsed_s", "labelling_time_s",
     "solves_per_s", "mb_per_s", "messages_per_s", "frames_per_s", "frames_per_s_per_worker",
     # tune: a fit's, a cross-validation's and the search's time
     "fit_time_s", "cv_time_s", "wall_time_s"}
)
"""Report fields that time this run on this machine: they differ between two runs of the
same data, so they stay out of the reports git tracks (see :func:`write_report_atomically`)."""


def split_timings(obj: Any) -> tuple[Any, Any]:
    """``obj`` without the fields named in :data:`TIMING_KEYS` (at any depth), and those
    fields alone in the same nesting (None where there are none)."""
    if isinstance(obj, dict):
        kept: dict[str, Any] = {}
        times: dict[str, Any] = {}
        for key, value in obj.items():
            if key in TIMING_KEYS:
                times[key] = value
                continue
            kept[key], sub = split_timings(value)
            if sub is not None:
                times[key] = sub
        return kept, times or None
    if isinstance(obj, list):
        parts = [split_timings(v) for v in obj]
        subs = [t for _, t in parts]
        return [k for k, _ in parts], subs if any(t is not None for t in subs) else None
    return obj, None


def write_report_atomically(report: dict[str, Any], path: str | os.PathLike[str], timings_dir: str | os.PathLike[str]) -> Path:
    """Write ``report`` to ``path`` without its timings, and the timings to
    ``timings_dir/<name>`` (gitignored, not a DVC output): rerunning a stage on the same
    data leaves the report, and so git and dvc.lock, as they were. MLflow keeps the timings too."""
    kept, times = split_timings(report)
    target = write_json_atomically(kept, path)
    write_json_atomically(times or {}, Path(timings_dir) / Path(path).name)
    return target


def write_text_atomically(text: str, path: str | os.PathLike[str]) -> Path:
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def read_json(path: str | os.PathLike[str], error: type[Exception] | None = None, hint: str = "rerun the stage that writes it") -> Any:
    """Parse the JSON file at ``path``, or raise ``error`` (default
    ``ContactguardError``) as one line naming the file, what is wrong and ``hint``
    (what to do)."""
    from contactguard.errors import ContactguardError

    p = Path(path)
    cls = error or ContactguardError
    if not p.exists():
        raise cls(f"{p}: not found; {hint}")
    try:
        return json.loads(p.read_text())
    except json.JSONDecodeError as err:
        raise cls(f"{p}: not valid JSON ({err.msg}, line {err.lineno}); {hint}") from None
    except UnicodeDecodeError:
        raise cls(f"{p}: not valid JSON (not UTF-8 text); {hint}") from None


def sha256_bytes(data: bytes) -> str:
    import hashlib

    return hashlib.sha256(data).hexdigest()


def sha256_file(path: str | os.PathLike[str]) -> str:
    """Hex sha256 of a file, read in 1 MiB blocks (data hashes, model hashes)."""
    import hashlib

    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _json_default(obj: Any) -> Any:
    # numpy scalars and paths show up in reports; everything else is a bug.
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
