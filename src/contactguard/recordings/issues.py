"""What a reader found wrong with a recording and what it did about it.

A reader either repairs a fault in a documented, counted way (an
:class:`Issue` with ``action="repaired"``), notes something a user should
know that changed no data (``action="noted"``), or refuses the recording with
a :class:`~contactguard.errors.RecordingError` whose one-line message names
the file, the record and what is wrong. With ``strict=True`` every repair is
a refusal instead, but for the configured fill of short runs of lost peaks. ``docs/recordings.md`` lists every kind.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

from contactguard.errors import RecordingError

Action = Literal["repaired", "noted"]

# Every kind of issue a reader reports; docs/recordings.md explains each.
REPAIR_KINDS = (
    "truncated",  # MCAP ended early or is corrupt past some point: complete chunks kept
    "reordered",  # rows out of time order: sorted by t_ns
    "duplicate_time",  # repeated t_ns: the first row kept
    "nan_filled",  # short runs of lost peaks held at the last valid value
    "non_numeric",  # a non-numeric cell read as NaN (a lost peak)
    "bad_time",  # a row whose t_ns is missing or not an integer: dropped
    "extra_columns",  # columns the session does not declare: dropped
    "unreadable_image",  # an image that does not decode (or a missing file): frame dropped
    "bad_message",  # an MCAP message that does not decode or has the wrong length: dropped
    "time_from_log_time",  # no device time in the message: the MCAP log time used
)
# Repairs that a setting asks for, which strict mode therefore does not refuse.
CONFIGURED_REPAIRS = ("nan_filled",)
NOTE_KINDS = (
    "no_camera",  # the session has no camera frames
    "no_motors",  # the session has no motor states
    "nan_remaining",  # runs of lost peaks longer than the fill limit, left as NaN
    "frame_index_from_order",  # frames carried no index: numbered in time order
    "meta_from_manifest",  # role/material/placement_id (or session_id) from manifest.csv
    "meta_inferred",  # rates, channel or motor names derived from the data
    "ignored_topic",  # a topic not named in source.topics
)


@dataclass(frozen=True)
class Issue:
    """One finding about one recording.

    ``record`` names where: ``"fbg.csv row 12"``, ``"topic /cm/fbg/wavelengths"``,
    ``"camera/frames.csv"``. ``count`` is how many rows, cells or messages it touched.
    """

    file: str
    record: str
    kind: str
    action: Action
    count: int
    detail: str

    def line(self) -> str:
        return f"{self.file}: {self.record}: {self.detail}"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class IssueLog:
    """Collects the issues of one recording; refuses repairs when ``strict``."""

    def __init__(self, file: str | Path, strict: bool = False) -> None:
        self.file = str(file)
        self.strict = strict
        self.issues: list[Issue] = []

    def repair(self, kind: str, record: str, count: int, detail: str) -> None:
        """Record a repair, or raise :class:`RecordingError` in strict mode.

        ``nan_filled`` is the exception: lost peaks are ordinary data, and
        filling them is what ``source.fill_nan_max_samples`` asks for (0 turns it off).
        """
        assert kind in REPAIR_KINDS, kind
        if self.strict and kind not in CONFIGURED_REPAIRS:
            raise RecordingError(
                f"{self.file}: {record}: {detail}; source.strict=true refuses repairs "
                "(set source.strict=false to accept them, or fix the recording)"
            )
        self.issues.append(Issue(self.file, record, kind, "repaired", int(count), detail))

    def note(self, kind: str, record: str, count: int, detail: str) -> None:
        assert kind in NOTE_KINDS, kind
        self.issues.append(Issue(self.file, record, kind, "noted", int(count), detail))

    def refuse(self, record: str, what: str) -> RecordingError:
        """An error to raise: ``file: record: what``, on one line."""
        return RecordingError(f"{self.file}: {record}: {what}".replace("\n", " "))
