"""A model with actuation inputs (the motor state and the cable residuals),
replayed as ``contactguard sonify`` and ``demo`` replay a recording: its motor
topic streamed beside the FBG samples scores exactly the samples align kept,
with align's feature rows and batch prediction's probabilities; a hole in the
motor state sounds as the sensor lost. Live, the same recording sent as FBG
and motor packets (UDP) gives the same probabilities; a motor stream that
stops while the FBG samples go on reports the sensor lost; an LSL stream,
FBG only, is refused in one line."""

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
    spec = {**params.align.features.model_dump(), "actuation": True, "actuation_signals": ["position", "cable_residual", "tension"], "actuation_for": "all"}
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
    # an LSL inlet carries FBG only: refused before the runner starts; udp, osc and replay carry the motors
    with pytest.raises(ModelError) as err:
        require_stream_inputs(model, "lsl")
    assert "\n" not in str(err.value) and "runner.stream.kind=lsl carries FBG channels only" in str(err.value)
    for kind in ("udp", "osc", "replay"):
        require_stream_inputs(model, kind)
    # live, the motors named in runner.stream.motor_names must be the model's
    with pytest.raises(ModelError, match=r"runner.stream.motor_names.*\['a', 'b'\]"):
        detector.attach_motors(["a", "b"], "model m, runner.stream.motor_names")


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


def _packets(recording: Session) -> list[bytes]:
    """The recording as a rig's bridge sends it: FBG and motor packets (float64)
    in time order, each motor state before the samples at or after its time."""
    from contactguard.online import packet
    from contactguard.online.sources import ReplaySource

    src = ReplaySource(recording, speed=0, motors=True)
    out, m = [], 0
    while (r := src.receive(0.0)) >= 0:
        if r == 2:
            out.append(packet.encode(m, src.motor_t_ns, src.motor_values, float64=True, magic=packet.MOTOR_MAGIC))
            m += 1
        elif r == 1:
            out.append(packet.encode(src.seq, src.t_ns, src.values, float64=True))
    return out


def _live_runner(model: Any, cfg: RunnerConfig, out_port: int) -> tuple[Any, Any]:
    from contactguard.online.osc import OscOut
    from contactguard.online.runner import Runner
    from contactguard.online.sources import UdpSource

    detector, _ = build_detector(model, cfg)
    motors = detector.attach_motors(cfg.stream.motor_names, "model under test, runner.stream.motor_names")
    src = UdpSource("127.0.0.1", 0, len(model.channel_names), motor_values=len(motors.state_names))
    return Runner(detector, src, OscOut("127.0.0.1", out_port), cfg, trace=True), src


# motor_poll_s: after a motor state the runner polls for the sample that follows
# instead of blocking; it must hear the same samples and give the same probabilities
@pytest.mark.parametrize("motor_poll_s", [0.0, 0.0005])
def test_live_udp_with_motor_packets_gives_batch_probabilities_on_alignss_samples(actuated: dict[str, Any], motor_poll_s: float) -> None:
    import socket
    import threading
    import time

    from online.test_runner import Receiver

    model = load_model(str(actuated["folder"]))
    receiver = Receiver()
    cfg = RunnerConfig(model_uri="unused", sensor_timeout_s=5.0, stream={"motor_poll_s": motor_poll_s})
    runner, src = _live_runner(model, cfg, receiver.port)
    packets = _packets(actuated["recording"])
    th = threading.Thread(target=runner.run, kwargs={"duration_s": 30.0}, daemon=True)
    th.start()
    assert runner.ready.wait(5)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for i, data in enumerate(packets):
        tx.sendto(data, src.address)
        if i % 50 == 49:
            time.sleep(0.002)  # no burst longer than the receive buffer
    # a reordered motor state (older than the one held) is dropped, never used
    tx.sendto(packets[0] if packets[0][:4] == b"CGMO" else packets[1], src.address)
    tx.close()
    n_fbg = len(actuated["all_t"])
    end = time.monotonic() + 10
    while runner.stats.motor_states_stale == 0 and time.monotonic() < end:
        time.sleep(0.01)
    runner.stop()
    th.join(5)
    runner.out.close()
    src.close()
    receiver.close()
    offline, columns = actuated["offline"], actuated["columns"]
    stats = runner.snapshot()
    assert stats.received == n_fbg and stats.dropped == {} and stats.motor_states_stale == 1
    assert stats.motor_states == len(packets) - n_fbg
    # the samples without a motor state in time are not scored, as align drops them
    assert stats.motor_missing == n_fbg - len(offline)
    t, p, _ = runner.trace_arrays()
    np.testing.assert_array_equal(t, offline["t_ns"].to_numpy())
    batch = actuated["clf"].predict_proba(offline[columns].to_numpy())[:, 1]
    assert np.abs(p - batch).max() <= 1e-6
    assert np.abs(runner.detector.features - offline[columns].to_numpy()[-1]).max() <= 1e-9


# a poll after each motor state longer than the sensor timeout must not delay the watchdog
@pytest.mark.parametrize("motor_poll_s", [0.0005, 0.5])
def test_a_live_motor_stream_that_stops_reports_the_sensor_lost(actuated: dict[str, Any], motor_poll_s: float) -> None:
    import socket
    import threading
    import time

    from contactguard.online import packet
    from online.test_runner import Receiver

    model = load_model(str(actuated["folder"]))
    receiver = Receiver()
    cfg = RunnerConfig(model_uri="unused", sensor_timeout_s=0.1, stream={"motor_poll_s": motor_poll_s})
    runner, src = _live_runner(model, cfg, receiver.port)
    th = threading.Thread(target=runner.run, kwargs={"duration_s": 10.0}, daemon=True)
    th.start()
    assert runner.ready.wait(5)
    rec = actuated["recording"]
    fbg = rec.fbg[model.channel_names].to_numpy()
    state = rec.motors[["position_left_m", "position_right_m", "tension_left_n", "tension_right_n"]].to_numpy()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t0 = time.monotonic_ns()
    stopped_at = 0  # just after the last sample with a motor state was sent
    for i in range(100):  # 1 s at 100 Hz, the motors stop after 0.5 s
        t = t0 + i * 10_000_000
        if i < 50:
            tx.sendto(packet.encode(i, t - 1_000_000, state[i], float64=True, magic=packet.MOTOR_MAGIC), src.address)
        tx.sendto(packet.encode(i, t, fbg[i], float64=True), src.address)
        if i == 49:
            stopped_at = time.monotonic_ns()
        time.sleep(max(0.0, (t + 10_000_000 - time.monotonic_ns()) / 1e9))
    tx.close()
    time.sleep(0.05)
    runner.stop()
    th.join(5)
    runner.out.close()
    src.close()
    receiver.close()
    sensor = [(ts, v) for ts, a, v in receiver.messages if a.endswith("/sensor")]
    ok_at = min(ts for ts, v in sensor if v == 1)
    lost_after = [ts for ts, v in sensor if v == 0 and ts > stopped_at]
    assert ok_at < stopped_at and lost_after, sensor
    # lost within the timeout (slack for a loaded machine), and the FBG samples went on without a probability
    assert 0.099 <= (lost_after[0] - stopped_at) / 1e9 <= 0.1 + 0.25
    assert runner.stats.sensor_lost_events >= 1 and runner.stats.motor_missing >= 40
    assert len(receiver.values("probability")) <= 51


@pytest.fixture(scope="module")
def localised(actuated: dict[str, Any], tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """An FBG-only detector whose location regressor also reads the cable
    residuals (``actuation_for: regressors``) and corrects their profile's
    baseline, as train ships it: one model.onnx."""
    import onnx
    from sklearn.ensemble import GradientBoostingClassifier

    from contactguard.learners.base import Knobs
    from contactguard.learners.baseline import ProfileBaseline, residual_columns
    from contactguard.learners.regressor import Regressor, merge_outputs

    params = load_params(ROOT / "params.yaml")
    rec = actuated["recording"]
    s = sy.make_session("free0", sy.Scene(obstacles=(sy.Oval(228, 128, 22, 15, 30),)), placement_id="free0", duration_s=8.0, seed=0)
    labels = label_frames(s.frames, params.vision, progress=False)
    spec = {**params.align.features.model_dump(), "actuation": True, "actuation_signals": ["cable_residual"], "actuation_for": "regressors"}
    cfg = AlignConfig.model_validate({**params.align.model_dump(), "features": spec})
    motors = rec.motors.assign(session_id="free0")
    offline, _, meta, _ = build_dataset(s.sessions, s.fbg, labels, s.ground_truth, cfg, motors=motors, progress=False)
    det_cols, reg_cols = meta["feature_columns"], meta["regressor_columns"]
    x, y = offline[det_cols].to_numpy(), offline["label"].to_numpy()
    clf = GradientBoostingClassifier(n_estimators=30, max_depth=3, learning_rate=0.3, random_state=0).fit(x, y)
    xr = offline[det_cols + reg_cols].to_numpy(np.float32)
    has = np.isfinite(xr).all(axis=1)
    assert 0 < (~has).sum() < 0.4 * len(has)  # the motor lags and the hole: samples without a motor state
    # a target the residuals tell (the norm), so that a regressor ignoring them would fail the check below
    target = offline["cable_res_norm_ppm"].to_numpy()
    # with its profile baseline, as train ships the location regressor on the cable residuals
    baseline = ProfileBaseline(residual_columns(det_cols + reg_cols))
    loc = Regressor("sklearn_gbm", Knobs(n_estimators=40, max_depth=3, learning_rate=0.3), baseline=baseline).fit(xr[has], target[has]).to_onnx("location")
    merged = merge_outputs(onnx.load_from_string(export_onnx(clf, x.shape[1])), {"location": loc}).SerializeToString()
    folder = write_model_folder(
        tmp_path_factory.mktemp("models") / "sklearn_gbm", clf, merged, meta["channel_names"], meta["features"],
        feature_columns=det_cols, regressor_columns=reg_cols, targets={"location": {"unit": "mm", "label": "label_s_mm"}},
        thresholds={"on": 0.5, "off": 0.5, "min_hold_s": 0.0},
    )
    return {"folder": folder, "clf": clf, "offline": offline, "det": det_cols, "has": has, "recording": rec}


def test_a_localiser_that_reads_the_motor_state_beside_an_fbg_only_detector(localised: dict[str, Any]) -> None:
    model = load_model(str(localised["folder"]))
    assert model.input_columns == model.feature_columns + model.regressor_columns and len(model.regressor_columns) == 13
    detector, notes = build_detector(model, RunnerConfig(model_uri="unused"))
    # the numba walk with the baseline, not ONNX Runtime's fallback
    assert any(n.startswith("regressor location: numba-") and "with its baseline" in n for n in notes), notes
    assert detector.takes_motors and detector.location_needs_motors and not detector.needs_motors
    trace = replay_trace(detector, localised["recording"])
    offline = localised["offline"]
    # the detector scores every sample align kept, those without a motor state included, as batch prediction
    np.testing.assert_array_equal(trace.t_ns, offline["t_ns"].to_numpy())
    batch = localised["clf"].predict_proba(offline[localised["det"]].to_numpy())[:, 1]
    assert np.abs(trace.p - batch).max() <= 1e-6
    # while in collision, the location of batch prediction (model.onnx on align's rows); none without a motor state
    values = model.values(offline)["location"]
    has, on = localised["has"], trace.state == 1
    assert np.isnan(values[~has]).all() and on[has].sum() > 20 and on[~has].sum() > 0
    assert np.abs(trace.location[on & has] - values[on & has]).max() <= 1e-6
    assert np.isnan(trace.location[on & ~has]).all()
    # with no motor state at all (a recording without its motors) the alarm still sounds, with no location
    rec = localised["recording"]
    detector, _ = build_detector(model, RunnerConfig(model_uri="unused"))
    bare = replay_trace(detector, Session(meta=rec.meta, fbg=rec.fbg, frames=rec.frames, motors=rec.motors.iloc[0:0]))
    np.testing.assert_array_equal(bare.state, trace.state)
    assert np.isnan(bare.location).all()
    # and live on a stream without motors (LSL): no refusal, a note
    notes = require_stream_inputs(model, "lsl")
    assert len(notes) == 1 and "/location and /force are not sent" in notes[0]
