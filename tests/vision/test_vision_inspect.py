"""``contactguard vision inspect``: on a simulated recording the default settings
raise no warning; on the same frames from a bright-on-dark camera they do, and
name the setting (vision.foreground) that makes the labels right again."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

import contactguard.config  # noqa: F401  (loads the section models in order)
from contactguard.config import load_params, with_overrides
from contactguard.recordings import mcap_io
from contactguard.recordings.session import Session
from contactguard.rig.config import SimConfig
from contactguard.rig.geometry import Capsule
from contactguard.rig.scenarios import SessionPlan, Stroke, build_rig
from contactguard.rig.simulator import simulate_session
from contactguard.vision.inspection import inspect_frames

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def simulated() -> Session:
    """A 4 s simulated session: the CM bends into a round ABS obstacle and back."""
    cfg = SimConfig(seed=7, placements=1, offline_duration_s=4.0, unseen=[], offline_probe_sessions=0, offline_free_sessions=0, workers=1)  # type: ignore[arg-type]
    rig = build_rig(cfg)
    k = int(np.argmin(np.abs(rig.free_bend_rad - np.deg2rad(20.0))))
    pts = rig.free_points_m[k]
    i = int(round(0.8 * (len(pts) - 1)))
    t = (pts[i] - pts[i - 1]) / np.hypot(*(pts[i] - pts[i - 1]))
    c = pts[i] + np.array([-t[1], t[0]]) * (rig.rod.radius_m + 5e-3 + 0.5e-3)
    plan = SessionPlan(
        session_id="inspect-abs", role="offline", material="abs", placement_id="t0", index=0, seed=11, duration_s=4.0,
        obstacle=Capsule((float(c[0]), float(c[1])), (float(c[0]), float(c[1])), 5e-3),
        strokes=(Stroke(float(np.deg2rad(40.0)), float(np.deg2rad(40.0)), 1.0, "hit"), Stroke(0.0, float(np.deg2rad(40.0)), 5.0, "rest")),
    )
    session, _ = simulate_session(plan, cfg, rig)
    return session


def inverted(session: Session) -> Session:
    """The same session seen by a camera that shows objects bright on a dark background."""
    frames = session.frames.copy()
    frames["data"] = [cv2.imencode(".png", 255 - cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_GRAYSCALE))[1].tobytes() for b in frames["data"]]
    return Session(meta=session.meta, fbg=session.fbg, frames=frames, motors=session.motors, ground_truth=session.ground_truth)


def test_default_settings_on_the_simulators_camera_raise_no_warning(simulated: Session) -> None:
    cfg = load_params(ROOT / "params.yaml").vision
    result = inspect_frames(simulated.frames, cfg)
    assert result.warnings == []
    assert result.valid == result.frames and 0 < result.collision < result.valid


def test_a_bright_on_dark_camera_is_warned_about_and_the_polarity_setting_fixes_it(simulated: Session) -> None:
    cfg = load_params(ROOT / "params.yaml").vision
    reference = inspect_frames(simulated.frames, cfg)
    # given the frames of a bright-on-dark camera, when inspected with today's settings
    bright = inverted(simulated)
    wrong = inspect_frames(bright.frames, cfg)
    # then the labels are useless and a warning names the setting to change
    assert wrong.collision in (0, wrong.valid) or wrong.valid < 0.5 * wrong.frames
    assert any("set vision.foreground=bright" in w for w in wrong.warnings)
    # and with foreground=bright (the threshold mirrored: the same grey level on the negative)
    fixed = inspect_frames(bright.frames, with_overrides(cfg, {"foreground": "bright", "threshold": 255 - cfg.threshold}))
    # the warnings are gone and every frame gets the label the original camera gave it
    assert fixed.warnings == []
    assert fixed.labels["collision"].tolist() == reference.labels["collision"].tolist()
    assert fixed.labels["valid"].tolist() == reference.labels["valid"].tolist()


def test_the_command_warns_writes_a_montage_and_exits_1_under_strict(simulated: Session, in_tmp_project: Path) -> None:
    rec = in_tmp_project / "cam" / "bright.mcap"
    mcap_io.write_session(inverted(simulated), rec)

    def run(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-c", "from contactguard.cli import main; main()", "vision", "inspect", str(rec), "--out", "insp", *args],
            capture_output=True, text=True, timeout=120, cwd=in_tmp_project,
        )

    # when inspected with today's settings: one line per warning on stderr, exit 0, 1 with --strict
    plain, strict = run(), run("--strict")
    assert plain.returncode == 0 and strict.returncode == 1, strict.stderr
    warnings = strict.stderr.strip().splitlines()
    assert warnings and all(w.startswith("warning: ") for w in warnings) and "Traceback" not in strict.stderr
    assert any("vision.foreground=bright" in w for w in warnings)
    summary = json.loads((in_tmp_project / "insp" / "bright.json").read_text())
    assert summary["warnings"] == [w.removeprefix("warning: ") for w in warnings]
    png = cv2.imread(str(in_tmp_project / "insp" / "bright.png"))
    assert png is not None and png.shape[0] > 200 and png.shape[1] > 600
    # when the setting it names is tried: no warning, exit 0 even under --strict
    ok = run("foreground=bright", "threshold=135", "--strict")
    assert ok.returncode == 0, ok.stderr
    assert ok.stderr == "" and "no warning" in ok.stdout and "dvc exp run -S vision.foreground=bright -S vision.threshold=135" in ok.stdout
    assert json.loads((in_tmp_project / "insp" / "bright.json").read_text())["warnings"] == []


def test_an_unknown_setting_is_one_line_naming_it(simulated: Session, in_tmp_project: Path) -> None:
    rec = in_tmp_project / "rec.mcap"
    mcap_io.write_session(simulated, rec)
    out = subprocess.run(
        [sys.executable, "-c", "from contactguard.cli import main; main()", "vision", "inspect", str(rec), "polarity=bright"],
        capture_output=True, text=True, timeout=120, cwd=in_tmp_project,
    )
    assert out.returncode == 2 and out.stderr.count("\n") == 1
    assert "vision.polarity: no such vision setting" in out.stderr
