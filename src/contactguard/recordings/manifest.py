"""The optional manifest of a source folder: ``manifest.csv`` at its root.

One row per recording that needs its metadata supplied or corrected::

    recording,session_id,role,material,placement_id
    2024-05-02/run01.mcap,,offline,abs,p1
    2024-05-02/run02.mcap,,offline,abs,p2
    hand_trials/h01,hand-01,unseen,hand,hand

``recording`` is the MCAP file or CSV session folder, relative to the source
folder, with ``/`` separators. Every other column is optional; an empty cell
keeps what the recording says. A value given here wins over the recording's
own metadata. Columns other than these, a row naming no recording that
exists, two rows for one recording and an unknown role are refused.
"""

from __future__ import annotations

import csv
from pathlib import Path

from contactguard.errors import RecordingError
from contactguard.recordings.reading import MANIFEST_FIELDS
from contactguard.recordings.session import ROLES

COLUMNS = ("recording", *MANIFEST_FIELDS)


def read_manifest(path: Path, known: set[str]) -> dict[str, dict[str, str]]:
    """Rows of ``path`` keyed by recording; ``known`` are the recordings found.

    Returns an empty mapping when the file does not exist.
    """
    path = Path(path)
    if not path.is_file():
        return {}
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise RecordingError(f"{path}: cannot be read as CSV ({err.__class__.__name__}: {err})") from None
    rows = [r for r in rows if any(cell.strip() for cell in r)]
    if not rows:
        return {}
    header = [h.strip() for h in rows[0]]
    unknown = [h for h in header if h not in COLUMNS]
    if unknown or "recording" not in header:
        what = f"unknown column(s) {', '.join(unknown)}" if unknown else "no 'recording' column"
        raise RecordingError(f"{path}: header: {what}; the columns are {', '.join(COLUMNS)}")
    out: dict[str, dict[str, str]] = {}
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise RecordingError(f"{path}: line {line}: {len(row)} cells for {len(header)} columns")
        values = {h: v.strip() for h, v in zip(header, row, strict=True)}
        rec = values.pop("recording").strip("/").replace("\\", "/")
        if rec not in known:
            hint = f"; found: {', '.join(sorted(known)[:5])}" if known else ""
            raise RecordingError(f"{path}: line {line}: recording {rec!r} is not an MCAP file or CSV session folder under {path.parent}{hint}")
        if rec in out:
            raise RecordingError(f"{path}: line {line}: recording {rec!r} is listed twice")
        role = values.get("role", "")
        if role and role not in ROLES:
            raise RecordingError(f"{path}: line {line}: role {role!r} is not one of {', '.join(ROLES)}")
        out[rec] = {k: v for k, v in values.items() if v}
    return out
