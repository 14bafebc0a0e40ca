"""A model with actuation inputs (the motor state and the cable residuals),
replayed as ``contactguard sonify`` and ``demo`` replay a recording: its motor
topic streamed beside the FBG samples scores exactly the samples align kept,
with align's feature rows and batch prediction's probabilities; a hole in the
motor state sounds as the sensor lost; the live runner refuses the model in
one line."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from contactguard.artifact import load as load_model
from contactguard.config import load_params
from contactguard.dataset.align import build_dataset
from contactguard.dataset.config import AlignConfig
from contactguard.errors import ModelError
from contactguard.online.config import RunnerConfig
from contactguard.online.inputs import require_stream_inputs
from contactguard.online.runner import build_detector, replay_trace
from contactguard.online.sound import audio_timeline
from contactguard.recordings.session import Session, SessionMeta
from contactguard.vision.labels import label_frames
from online.conftest import export_onnx, write_model_folder
from support import vision as sy

ROOT = Path(__file__).resolve().parents[2]
MOTOR_PERIOD_NS = 7_000_000  # not the FBG's 10 ms: the latest state is 0-6 ms back, 5 ms included
HOLE_S = (3.0, 3.2)  # no motor state here: align drops these samples, the replay scores none


@pytest.fixture(scope="module")
def actuated(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from sklearn.ensemble import GradientBoostingClassifier

    params = load_params(ROOT / "params.yaml")
    s = sy.make_session("free0", sy.Scene(obstacles=(sy.Oval(228, 128, 22, 15, 30),)), placement_id="free0", duration_s=8.0, seed=0)
    labels = label_frames(s.frames, params.vision, progress=False)
    t0 = int(s.fbg["t_ns"].min())
    t_motor = t0 - 2_000_000 + MOTOR_PERIOD_NS * np.arange(8.0e9 // MOTOR_PERIOD_NS + 2, dtype=np.int64)
    since = (t_motor - t0) / 1e9
    t_motor = t_motor[(since < HOLE_S[0]) | (since > HOLE_S[1])]
    phase = 2 * np.pi * 0.4 * (t_motor - t0) / 1e9
    motors = pd.DataFrame(
        {
            "session_id": "free0", "t_ns": t_motor,
            "position_left_m": 1e-3 * np.sin(phase), "position_right_m": -1e-3 * np.sin(phase),
            "tension_left_n": 5.0 + 2.0 * np.sin(phase) + 0.1 * np.cos(3 * phase), "tension_right_n": 5.0 - 2.0 * np.sin(phase),
        }
    )
    spec = {**params.align.features.model_dump(), "actuation": True, "actuation_signals": ["position", "cable_residual", "tension"]}
    cfg = AlignConfig.model_validate({**params.align.model_dump(), "features": spec})
    offline, _, meta, _ = build_dataset(s.sessions, s.fbg, labels, s.ground_truth, cfg, motors=motors, progress=False)
    columns = meta["feature_columns"]
    x, y = offline[columns].to_numpy(), offline["label"].to_numpy()
    assert 0.1 < y.mean() < 0.9  # both classes, so the model has something to tell
    clf = GradientBoostingClassifier(n_estimators=30, max_depth=3, learning_rate=0.3, random_state=0).fit(x, y)
    channels = meta["channel_names"]
    folder = write_model_folder(
        tmp_path_factory.mktemp("models") / "sklearn_gbm", clf, export_onnx(clf, x.shape[1]), channels, meta["features"], feature_columns=columns
    )
    recording = Session(
        meta=SessionMeta(session_id="free0", role="offline", material="abs", placement_id="free0", channel_names=channels, fbg_rate_hz=100.0),
        fbg=s.fbg.drop(columns="session_id"),
        frames=s.frames.drop(columns="session_id"),
        motors=motors.drop(columns="session_id"),
    )
    return {"folder": folder, "clf": clf, "offline": offline, "columns": columns, "recording": recording, "all_t": s.fbg["t_ns"].to_numpy()}


def test_replayed_with_its_motors_a_recording_gives_aligns_rows_and_batch_probabilities(actuated: dict[str, Any]) -> None:
    model = load_model(str(actuated["folder"]))
    detector, _ = build_detector(model, RunnerConfig(model_uri="unused"))
    assert detector.needs_motors
    offline, columns = actuated["offline"], actuated["columns"]
    trace = replay_trace(detector, actuated["recording"])

    # scored: exactly the samples align kept, those with a motor state 0-5 ms before them
    np.testing.assert_array_equal(trace.t_ns, offline["t_ns"].to_numpy())
    all_t = actuated["all_t"]
    assert 0.6 < len(trace.t_ns) / len(all_t) < 0.95  # the 6 ms lags and the hole are not
    batch = actuated["clf"].predict_proba(offline[columns].to_numpy())[:, 1]
    assert np.abs(trace.p - batch).max() <= 1e-6
    # the hole in the motor state is no input, and the sound says so (the sensor lost), never safe
    cfg = RunnerConfig(model_uri="unused")
    _, _, ok = audio_timeline(trace, 1000, cfg.sensor_timeout_s)
    since_s = np.arange(len(ok)) / 1000 + (trace.start_ns - all_t[0]) / 1e9
    assert not ok[(since_s > HOLE_S[0] + cfg.sensor_timeout_s + 0.02) & (since_s < HOLE_S[1])].any()
    assert ok[(since_s > 1.0) & (since_s < 2.0)].all()
    # the last sample's row, FBG features, motor state and cable residuals, is align's
    last = offline[columns].to_numpy()[-1]
    assert trace.t_ns[-1] == offline["t_ns"].iloc[-1]
    assert np.abs(detector.features - last).max() <= 1e-9
    assert len(detector.features) == len(columns) == 35 + 2 + 13 + 2


def test_a_recording_without_the_models_motor_inputs_is_refused_in_one_line(actuated: dict[str, Any]) -> None:
    model = load_model(str(actuated["folder"]))
    detector, _ = build_detector(model, RunnerConfig(model_uri="unused"))
    rec = actuated["recording"]
    no_motors = Session(meta=rec.meta, fbg=rec.fbg, frames=rec.frames, motors=rec.motors.iloc[0:0])
    with pytest.raises(ModelError) as err:
        replay_trace(detector, no_motors)
    assert "\n" not in str(err.value) and "has no motor state" in str(err.value)
    renamed = SessionMeta(**{**rec.meta.to_dict(), "motor_names": ["a", "b"]})
    with pytest.raises(ModelError) as err:
        replay_trace(detector, Session(meta=renamed, fbg=rec.fbg, frames=rec.frames, motors=rec.motors))
    assert "\n" not in str(err.value) and "position_left_m" in str(err.value) and "['a', 'b']" in str(err.value)
    # live, the packets carry FBG only: refused before the runner starts
    with pytest.raises(ModelError, match="carries FBG channels only"):
        require_stream_inputs(model, "runner.stream.kind=udp")


def test_sonify_renders_a_recording_through_a_model_with_motor_inputs(actuated: dict[str, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from typer.testing import CliRunner

    from contactguard.cli import app
    from contactguard.recordings import csv_io

    folder = tmp_path / "rec" / "free0"
    csv_io.write_session(actuated["recording"], folder)
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "free0.wav"
    res = CliRunner().invoke(app, ["sonify", str(folder), "-o", str(out), "--model", str(actuated["folder"])])
    assert res.exit_code == 0, res.output
    assert out.stat().st_size > 44 and "samples in collision" in res.output
