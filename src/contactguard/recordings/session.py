"""The in-memory form of one recorded session, shared by the simulator, the
MCAP and CSV writers and readers, and ingest.

Tables (pandas), times as integer nanoseconds:

``fbg``
    ``t_ns`` (int64, the interrogator's device time), then one float64 column
    per channel, named as in ``meta.channel_names``, holding the peak
    wavelength in nm; NaN where the interrogator lost the peak.
``frames``
    ``t_ns`` (int64, the camera's timestamp on the host clock: it carries the
    camera's latency and clock drift), ``frame_index`` (int64), ``encoding``
    ("jpeg" or "png"), ``data`` (bytes, the compressed image).
``motors``
    ``t_ns`` and, per motor name in ``meta.motor_names``,
    ``position_<name>_m`` (cable stroke) and ``tension_<name>_n``.
``ground_truth`` (simulated sessions only; never for training)
    ``t_ns`` (device time, one row per FBG sample), ``contact`` (int8),
    ``contact_s_m`` (arc length of the contact from the base, NaN if none),
    ``force_n``, ``penetration_m``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import pandas as pd

ROLES = ("offline", "unseen")
GROUND_TRUTH_COLUMNS = ("t_ns", "contact", "contact_s_m", "force_n", "penetration_m")
FRAME_COLUMNS = ("t_ns", "frame_index", "encoding", "data")


def channel_name(fibre: int, node: int) -> str:
    """Name of the FBG channel of ``fibre`` at ``node`` (both from 0)."""
    return f"f{fibre}_n{node}"


def motor_columns(motor_names: list[str]) -> list[str]:
    cols = ["t_ns"]
    cols += [f"position_{m}_m" for m in motor_names]
    cols += [f"tension_{m}_n" for m in motor_names]
    return cols


@dataclass
class SessionMeta:
    """What a session is. ``placement_id`` is the group for grouped cross-validation."""

    session_id: str
    role: str  # "offline" | "unseen"
    material: str  # "abs", "gelatin", "foam", "hand", or whatever a lab names it
    placement_id: str
    channel_names: list[str]
    fbg_rate_hz: float
    camera_rate_hz: float | None = None
    motor_names: list[str] = field(default_factory=lambda: ["left", "right"])
    seed: int | None = None
    # free-form: simulator truth (camera clock offset and drift, obstacle pose), rig notes
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "session_id": self.session_id,
            "role": self.role,
            "material": self.material,
            "placement_id": self.placement_id,
            "channel_names": list(self.channel_names),
            "fbg_rate_hz": self.fbg_rate_hz,
            "camera_rate_hz": self.camera_rate_hz,
            "motor_names": list(self.motor_names),
            "seed": self.seed,
            "extra": dict(self.extra),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SessionMeta:
        return cls(
            session_id=str(d["session_id"]),
            role=str(d["role"]),
            material=str(d["material"]),
            placement_id=str(d["placement_id"]),
            channel_names=[str(c) for c in d["channel_names"]],
            fbg_rate_hz=float(d["fbg_rate_hz"]),
            camera_rate_hz=None if d.get("camera_rate_hz") is None else float(d["camera_rate_hz"]),
            motor_names=[str(m) for m in d.get("motor_names", ["left", "right"])],
            seed=None if d.get("seed") is None else int(d["seed"]),
            extra=dict(d.get("extra", {})),
        )


@dataclass
class Session:
    meta: SessionMeta
    fbg: pd.DataFrame
    frames: pd.DataFrame
    motors: pd.DataFrame
    ground_truth: pd.DataFrame | None = None
