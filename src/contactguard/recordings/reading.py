"""What both readers do once the raw tables are out of the file: settle the
session's metadata (own record, manifest row, inference) and apply the shared
repairs, so an MCAP file and a CSV folder of the same session read the same."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from contactguard.recordings.issues import IssueLog
from contactguard.recordings.session import ROLES, GROUND_TRUTH_COLUMNS, Session, SessionMeta, motor_columns
from contactguard.recordings.tables import (
    drop_unreadable_images,
    empty_frames,
    empty_motors,
    estimate_rate_hz,
    fill_short_nan_runs,
    sort_unique_times,
    typed_frames,
    typed_ground_truth,
    typed_numeric,
)

# The SessionMeta fields a manifest row may supply or override.
MANIFEST_FIELDS = ("session_id", "role", "material", "placement_id")
DEFAULT_CHANNEL_NAMES = tuple(f"f{f}_n{n}" for f in range(3) for n in range(3))


@dataclass(frozen=True)
class ReadOptions:
    """How to read recordings beyond their topics and strictness.

    ``channel_names`` names the FBG values of recordings that carry no
    contactguard metadata (ROS 2 arrays); ``overrides`` is the recording's
    manifest row (empty values ignored).
    """

    channel_names: tuple[str, ...] = DEFAULT_CHANNEL_NAMES
    fill_nan_max_samples: int = 5
    verify_images: bool = False
    overrides: Mapping[str, str] = field(default_factory=dict)


def meta_to_strings(meta: SessionMeta) -> dict[str, str]:
    """The MCAP metadata record: strings as they are, everything else JSON text."""
    out = {}
    for k, v in meta.to_dict().items():
        out[k] = v if isinstance(v, str) else json.dumps(v)
    return out


def meta_from_strings(record: Mapping[str, str], log: IssueLog) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in record.items():
        if k in ("session_id", "role", "material", "placement_id"):
            out[k] = v
            continue
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            raise log.refuse(
                "metadata contactguard.session", f"field {k!r} is not JSON text ({v[:40]!r}); rewrite the file"
            ) from None
    return out


def settle_meta(
    found: Mapping[str, Any] | None,
    *,
    default_session_id: str,
    fbg_t_ns: pd.Series,
    frames_t_ns: pd.Series,
    motor_names: Sequence[str] | None,
    channel_names: Sequence[str],
    options: ReadOptions,
    log: IssueLog,
    meta_record: str,
) -> SessionMeta:
    """The session's metadata: its own record, then the manifest row, then inference.

    A role, material or placement_id that neither the recording nor the
    manifest gives is refused: guessing it would silently mislabel the split.
    """
    d: dict[str, Any] = dict(found or {})
    overrides = {k: v for k, v in options.overrides.items() if k in MANIFEST_FIELDS and str(v).strip()}
    if overrides:
        log.note(
            "meta_from_manifest",
            meta_record,
            len(overrides),
            "from the manifest: " + ", ".join(f"{k}={v}" for k, v in sorted(overrides.items())),
        )
    d |= overrides
    missing = [k for k in ("role", "material", "placement_id") if not str(d.get(k, "")).strip()]
    if missing:
        raise log.refuse(
            meta_record,
            f"no {', '.join(missing)} in the recording; add a row for it to manifest.csv "
            "at the source folder's root (see docs/recordings.md)",
        )
    if d["role"] not in ROLES:
        raise log.refuse(meta_record, f"role {d['role']!r} is not one of {', '.join(ROLES)}")
    d.setdefault("session_id", default_session_id)
    inferred = []
    if "channel_names" not in d:
        d["channel_names"] = list(channel_names)
        inferred.append("channel_names")
    if d.get("fbg_rate_hz") is None:
        rate = estimate_rate_hz(fbg_t_ns)
        d["fbg_rate_hz"] = rate if rate is not None else float("nan")
        inferred.append("fbg_rate_hz")
    if "camera_rate_hz" not in d:
        d["camera_rate_hz"] = estimate_rate_hz(frames_t_ns)
        inferred.append("camera_rate_hz")
    if "motor_names" not in d:
        d["motor_names"] = list(motor_names or [])
        inferred.append("motor_names")
    if inferred:
        log.note("meta_inferred", meta_record, len(inferred), "derived from the data: " + ", ".join(inferred))
    try:
        return SessionMeta.from_dict(d)
    except (KeyError, TypeError, ValueError) as err:
        raise log.refuse(meta_record, f"session metadata is not valid ({err.__class__.__name__}: {err})") from None


def finish_session(
    meta: SessionMeta,
    fbg: pd.DataFrame,
    frames: pd.DataFrame | None,
    motors: pd.DataFrame | None,
    ground_truth: pd.DataFrame | None,
    *,
    options: ReadOptions,
    log: IssueLog,
    records: Mapping[str, str],
) -> Session:
    """Apply the shared repairs; ``records`` names each table in messages."""
    channels = list(meta.channel_names)
    fbg = sort_unique_times(typed_numeric(fbg, ["t_ns", *channels]), log, records["fbg"])
    if fbg.empty:
        raise log.refuse(records["fbg"], "no FBG samples; a session needs its strain readings")
    fbg = fill_short_nan_runs(fbg, channels, options.fill_nan_max_samples, log, records["fbg"])

    if frames is None or frames.empty:
        frames = empty_frames()
        log.note("no_camera", records["frames"], 0, "no camera frames; the session cannot be labelled by vision")
    else:
        frames = sort_unique_times(typed_frames(frames), log, records["frames"])
        frames = typed_frames(drop_unreadable_images(frames, options.verify_images, log, records["frames"]))

    cols = motor_columns(list(meta.motor_names))
    if motors is None or motors.empty:
        motors = empty_motors(meta.motor_names)
        log.note("no_motors", records["motors"], 0, "no motor states")
    else:
        motors = sort_unique_times(typed_numeric(motors, cols), log, records["motors"])

    if ground_truth is not None and not ground_truth.empty:
        ground_truth = sort_unique_times(typed_ground_truth(ground_truth), log, records["ground_truth"])
    else:
        ground_truth = None
    return Session(meta=meta, fbg=fbg, frames=frames, motors=motors, ground_truth=ground_truth)


def check_ground_truth_columns(gt: pd.DataFrame, log: IssueLog, record: str) -> None:
    missing = [c for c in GROUND_TRUTH_COLUMNS if c not in gt.columns]
    if missing:
        raise log.refuse(record, f"missing column(s) {', '.join(missing)}")
