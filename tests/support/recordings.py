"""Sessions of synthetic numbers with the shape of real ones, for the tests and
benchmarks of the recordings package (not a simulator: no mechanics, the
values only look plausible and are reproducible from a seed)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from contactguard.recordings.session import Session, SessionMeta, channel_name


# the ROS 2 message definition of std_msgs/msg/Float64MultiArray, as a lab's
# interrogator node registers it (mcap_ros2's writer needs the full text)
FLOAT64_MULTIARRAY = """std_msgs/MultiArrayLayout layout
float64[] data
================================================================================
MSG: std_msgs/MultiArrayLayout
std_msgs/MultiArrayDimension[] dim
uint32 data_offset
================================================================================
MSG: std_msgs/MultiArrayDimension
string label
uint32 size
uint32 stride
"""


def synthetic_session(
    session_id: str = "s0",
    *,
    duration_s: float = 2.0,
    fbg_rate_hz: float = 100.0,
    camera_rate_hz: float | None = 30.0,
    fibres: int = 3,
    nodes: int = 3,
    image_size: tuple[int, int] = (64, 48),
    encoding: str = "png",
    role: str = "offline",
    material: str = "abs",
    placement_id: str = "p0",
    seed: int = 0,
    t0_ns: int = 1_700_000_000_000_000_000,
    ground_truth: bool = True,
    noise: int = 12,
) -> Session:
    """A session of ``duration_s`` seconds: FBG wavelengths near 1550 nm, a camera
    view of a bending rod (``image_size`` = width, height), two motors and a
    ground-truth contact that switches on in the middle third. ``noise`` is the
    camera's pixel noise amplitude (0 to 255), which sets how large a PNG is."""
    import cv2

    rng = np.random.default_rng(seed)
    channels = [channel_name(f, n) for f in range(fibres) for n in range(nodes)]
    n = int(round(duration_s * fbg_rate_hz))
    t = t0_ns + (np.arange(n, dtype=np.int64) * int(round(1e9 / fbg_rate_hz)))
    phase = 2 * np.pi * 0.5 * np.arange(n) / fbg_rate_hz
    bend = np.sin(phase)
    contact = ((np.arange(n) > n // 3) & (np.arange(n) < 2 * n // 3)).astype(np.int8)
    fbg = pd.DataFrame({"t_ns": t})
    for i, c in enumerate(channels):
        fibre = i // nodes
        strain = bend * np.cos(2 * np.pi * fibre / fibres) * 1e-3 + contact * 2e-4 * (i % nodes + 1)
        fbg[c] = 1550.0 + i * 2.0 + 1.2 * strain + rng.normal(0, 1e-3, n)
    fbg = fbg.astype({c: "float64" for c in channels} | {"t_ns": "int64"})

    motors = pd.DataFrame(
        {
            "t_ns": t,
            "position_left_m": 1e-3 * bend,
            "position_right_m": -1e-3 * bend,
            "tension_left_n": 2.0 + bend,
            "tension_right_n": 2.0 - bend,
        }
    )
    gt = pd.DataFrame(
        {
            "t_ns": t,
            "contact": contact,
            "contact_s_m": np.where(contact == 1, 0.02, np.nan),
            "force_n": contact * 0.3,
            "penetration_m": contact * 1e-4,
        }
    )

    frames_rows = []
    if camera_rate_hz:
        w, h = image_size
        m = int(duration_s * camera_rate_hz)
        ext = ".png" if encoding == "png" else ".jpg"
        for k in range(m):
            img = np.full((h, w, 3), 200, np.uint8)
            angle = np.sin(2 * np.pi * 0.5 * k / camera_rate_hz)
            tip = (int(w / 2 + angle * w / 3), int(h * 0.15))
            cv2.line(img, (w // 2, h - 1), tip, (40, 40, 40), max(2, w // 40))
            if noise > 0:
                img = cv2.add(img, rng.integers(0, noise, img.shape, dtype=np.uint8))
            ok, buf = cv2.imencode(ext, img)
            assert ok
            t_cam = t0_ns + int(round(k * 1e9 / camera_rate_hz)) + 15_000_000
            frames_rows.append((t_cam, k, encoding, buf.tobytes()))
    frames = pd.DataFrame(
        {
            "t_ns": pd.Series([r[0] for r in frames_rows], dtype="int64"),
            "frame_index": pd.Series([r[1] for r in frames_rows], dtype="int64"),
            "encoding": pd.Series([r[2] for r in frames_rows], dtype="str"),
            "data": pd.Series([r[3] for r in frames_rows], dtype="object"),
        }
    )
    meta = SessionMeta(
        session_id=session_id,
        role=role,
        material=material,
        placement_id=placement_id,
        channel_names=channels,
        fbg_rate_hz=fbg_rate_hz,
        camera_rate_hz=camera_rate_hz,
        motor_names=["left", "right"],
        seed=seed,
        extra={"camera_clock": {"offset_ns": 15_000_000, "drift_ppm": 0.0}},
    )
    return Session(meta=meta, fbg=fbg, frames=frames, motors=motors, ground_truth=gt if ground_truth else None)
