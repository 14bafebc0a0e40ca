"""Small rigs and plans for the simulator's tests."""

from __future__ import annotations

import numpy as np
import pytest

import contactguard.config  # noqa: F401  (loads the section models in order)
from contactguard.rig.config import SimConfig, UnseenSet
from contactguard.rig.geometry import Capsule
from contactguard.rig.scenarios import Rig, SessionPlan, Stroke, build_rig


def tiny_config(**changes: object) -> SimConfig:
    """The default rig with a dataset of a few seconds (one placement, one hand session)."""
    base = dict(
        seed=7,
        placements=1,
        offline_duration_s=3.0,
        unseen=[UnseenSet(material="hand", count=1, duration_s=3.0)],
        offline_probe_sessions=0,
        offline_free_sessions=0,
        workers=1,
    )
    base.update(changes)
    return SimConfig(**base)  # type: ignore[arg-type]


@pytest.fixture(scope="session")
def cfg() -> SimConfig:
    return tiny_config()


@pytest.fixture(scope="session")
def rig(cfg: SimConfig) -> Rig:
    return build_rig(cfg)


def obstacle_at_bend(rig: Rig, bend_deg: float, s_frac: float = 0.8, gap_m: float = 0.5e-3) -> Capsule:
    """A round obstacle (5 mm radius) just beside the free CM bent by ``bend_deg``
    (commanded), on the side it bends toward, ``gap_m`` from its surface."""
    k = int(np.argmin(np.abs(rig.free_bend_rad - np.deg2rad(bend_deg))))
    pts = rig.free_points_m[k]
    i = int(round(s_frac * (len(pts) - 1)))
    t = pts[i] - pts[i - 1]
    t /= np.hypot(*t)
    n = np.sign(bend_deg) * np.array([-t[1], t[0]])
    c = pts[i] + n * (rig.rod.radius_m + 5e-3 + gap_m)
    return Capsule((float(c[0]), float(c[1])), (float(c[0]), float(c[1])), 5e-3)


def sweep_plan(obstacle: Capsule | None, material: str, to_deg: float, duration_s: float = 4.0) -> SessionPlan:
    """Bend from straight to ``to_deg`` (commanded) at 40 deg/s, hold, come back."""
    strokes = (
        Stroke(float(np.deg2rad(to_deg)), float(np.deg2rad(40.0)), 1.0, "hit"),
        Stroke(0.0, float(np.deg2rad(40.0)), 5.0, "rest"),
    )
    return SessionPlan(
        session_id=f"test-{material}", role="offline", material=material, placement_id="t0", index=0,
        seed=11, duration_s=duration_s, obstacle=obstacle, strokes=strokes,
    )
