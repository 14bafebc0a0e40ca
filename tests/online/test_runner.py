"""The runner end to end on loopback: replay gives batch prediction's
probabilities, a UDP stream comes back as OSC, bad packets are dropped and
counted, and a silent sensor is reported lost within its timeout."""

from __future__ import annotations

import socket
import threading
import time
from typing import Any

import numpy as np
import pytest
from pythonosc.osc_message import OscMessage

from contactguard.decision import apply_hysteresis
from contactguard.online import packet
from contactguard.online.config import RunnerConfig, StreamConfig
from contactguard.artifact import load as load_model
from contactguard.online.osc import OscOut
from contactguard.online.runner import Runner, build_detector, replay_trace
from contactguard.online.sources import OscSource, ReplaySource, UdpSource
from online.conftest import LocatedModel, TinyModel, session

PREFIX = "/contactguard"


def _cfg(**kw: Any) -> RunnerConfig:
    return RunnerConfig(model_uri="unused", **kw)


class Receiver:
    """An OSC receiver socket on loopback, read in a thread: (arrival ns, address, value)."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # a replay sends hundreds of datagrams in a burst while this thread
        # waits for the GIL; the default buffer (~200 KB) drops some of them
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.messages: list[tuple[int, str, Any]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(1024)
            except TimeoutError:
                continue
            msg = OscMessage(data)
            self.messages.append((time.monotonic_ns(), msg.address, msg.params[0]))

    def values(self, name: str) -> list[Any]:
        return [v for _, a, v in self.messages if a == f"{PREFIX}/{name}"]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        self.sock.close()


@pytest.fixture()
def receiver() -> Any:
    r = Receiver()
    yield r
    r.close()


def ingest_filled(fbg: Any, channels: list[str], max_run: int = 5) -> np.ndarray:
    """The wavelengths as ingest stores them: short runs of lost peaks held."""
    from contactguard.recordings.issues import IssueLog
    from contactguard.recordings.tables import fill_short_nan_runs

    return fill_short_nan_runs(fbg, channels, max_run, IssueLog("test"), "fbg")[channels].to_numpy()


def test_replay_gives_the_probabilities_and_states_of_batch_prediction(tiny_model: TinyModel, receiver: Receiver) -> None:
    """Given a recording with lost peaks, the runner scores every sample, the
    lost peaks held as ingest holds them, with batch prediction's
    probabilities and evaluation's states."""
    s = session(seed=21, nan_rows=(5, 6, 300))
    model = load_model(str(tiny_model.folder))
    cfg = _cfg()
    detector, _ = build_detector(model, cfg)
    # 20x real time: fast, and slow enough for the receiver to keep every datagram
    src = ReplaySource(s, speed=20)
    runner = Runner(detector, src, OscOut("127.0.0.1", receiver.port), cfg, trace=True)
    stats = runner.run(duration_s=20)
    runner.out.close()
    assert stats.ended == "end of stream"
    t, p, state = runner.trace_arrays()
    assert stats.received == len(s.fbg) == len(p) and stats.dropped == {} and stats.lost_peaks_dropped == 0
    batch = tiny_model.batch_probabilities(ingest_filled(s.fbg, tiny_model.channel_names))
    assert np.abs(p - batch).max() <= 1e-6
    np.testing.assert_array_equal(state, apply_hysteresis(batch, t, detector.thresholds))
    assert 0 < state.sum() < len(state)  # the session does hold a collision to detect
    # replay_trace (sonify, demo) is the same path
    tr = replay_trace(detector, s)
    np.testing.assert_array_equal(tr.p, p)
    # when the stream ends the sensor is reported lost: the silence after is not "safe"
    assert _wait_for(lambda: receiver.values("sensor")[-1:] == [0], 2.0)
    assert receiver.values("sensor")[-2:] == [1, 0]


def test_replay_sends_location_and_force_of_batch_prediction_while_in_collision(located_model: LocatedModel, receiver: Receiver) -> None:
    """While the state is collision, every sample's /location and /force are the
    regressors' batch predictions on the same samples (|delta| <= 1e-6); none
    is sent while it is not."""
    s = session(seed=21)
    model = load_model(str(located_model.folder))
    cfg = _cfg()
    detector, notes = build_detector(model, cfg)
    assert any(n.startswith("regressor location: numba-") for n in notes), notes
    runner = Runner(detector, ReplaySource(s, speed=20), OscOut("127.0.0.1", receiver.port), cfg, trace=True)
    assert runner.run(duration_s=20).ended == "end of stream"
    runner.out.close()
    t, p, state = runner.trace_arrays()
    raw = ingest_filled(s.fbg, located_model.tiny.channel_names)
    on = state == 1
    assert 0 < on.sum() < len(on)
    batch_loc = located_model.batch_values(raw, "location")
    batch_force = located_model.batch_values(raw, "force")
    assert np.ptp(batch_loc[on]) > 1.0  # the values do vary over the contact
    assert _wait_for(lambda: len(receiver.values("location")) == on.sum() and len(receiver.values("force")) == on.sum(), 3.0)
    got_loc = np.asarray(receiver.values("location"))
    got_force = np.asarray(receiver.values("force"))
    assert np.abs(got_loc - batch_loc[on]).max() <= 1e-6
    assert np.abs(got_force - batch_force[on]).max() <= 1e-6
    # the detector's own value (the trace) is NaN while the state is off
    loc = np.asarray(runner.trace_location)
    assert np.isnan(loc[~on]).all() and np.abs(loc[on] - batch_loc[on]).max() <= 1e-6


def _start(runner: Runner, duration_s: float = 10.0) -> threading.Thread:
    th = threading.Thread(target=runner.run, kwargs={"duration_s": duration_s}, daemon=True)
    th.start()
    assert runner.ready.wait(5)
    return th


def _wait_for(pred, timeout_s: float = 3.0) -> bool:  # noqa: ANN001
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.005)
    return False


# busy_poll_s: the runner polls without blocking between samples; it must hear the same
@pytest.mark.parametrize("busy_poll_s", [0.0, 0.002])
def test_udp_round_trip_with_every_kind_of_bad_packet(tiny_model: TinyModel, receiver: Receiver, busy_poll_s: float) -> None:
    model = load_model(str(tiny_model.folder))
    cfg = _cfg(sensor_timeout_s=0.5, stream={"busy_poll_s": busy_poll_s})
    detector, _ = build_detector(model, cfg)
    src = UdpSource("127.0.0.1", 0, len(tiny_model.channel_names))
    runner = Runner(detector, src, OscOut("127.0.0.1", receiver.port, PREFIX), cfg)
    th = _start(runner)
    s = session(seed=5, duration_s=2.0)
    raw = s.fbg[tiny_model.channel_names].to_numpy()
    t = s.fbg["t_ns"].to_numpy()
    good = [packet.encode(i, int(t[i]), raw[i], float64=True) for i in range(len(raw))]
    bad = {
        "short": good[0][:15],
        "oversized": good[0] + b"\0" * 7,
        "garbage": b"\x13\x37" * 40,
        "bad_version": good[0][:4] + b"\x09" + good[0][5:],
        "wrong_channels": packet.encode(0, 0, raw[0][:5]),
    }
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    t0 = time.monotonic_ns()
    for i, g in enumerate(good):
        tx.sendto(g, src.address)
        if i % 40 == 0:
            for b in bad.values():
                tx.sendto(b, src.address)
        if i % 20 == 0:
            # at the recording's pace: the hold times run on the runner's clock
            time.sleep(max(0.0, (t[i] - t[0] - (time.monotonic_ns() - t0)) / 1e9))
    tx.close()
    assert _wait_for(lambda: len(receiver.values("probability")) >= len(good))
    runner.stop()
    th.join(3)
    runner.out.close()
    src.close()
    n_bad = len(range(0, len(good), 40))
    assert runner.stats.dropped == {k: n_bad for k in bad}
    assert runner.stats.received == len(good) and runner.stats.duplicates_dropped == runner.stats.reordered_dropped == 0
    got = np.asarray(receiver.values("probability"))
    # OSC floats are float32
    np.testing.assert_allclose(got, tiny_model.batch_probabilities(raw), atol=1e-6)
    # lost until the first sample, ok before its probability
    names = [(a.rsplit("/", 1)[1], v) for _, a, v in receiver.messages if not a.endswith("heartbeat")]
    assert names[0] == ("sensor", 0)
    assert names.index(("sensor", 1)) < [n for n, _ in names].index("probability")
    states = receiver.values("state")
    assert 1 in states and states[0] == 0


def test_heartbeat_ten_a_second_and_status_once_a_second_without_input(tiny_model: TinyModel, receiver: Receiver) -> None:
    model = load_model(str(tiny_model.folder))
    cfg = _cfg()
    detector, _ = build_detector(model, cfg)
    src = UdpSource("127.0.0.1", 0, 9)
    runner = Runner(detector, src, OscOut("127.0.0.1", receiver.port), cfg)
    runner.run(duration_s=1.25)
    runner.out.close()
    src.close()
    time.sleep(0.05)
    beats = receiver.values("heartbeat")
    assert 12 <= len(beats) <= 14 and beats == list(range(len(beats)))
    assert receiver.values("state") == [0, 0]  # at the start and after a second
    # lost at the start, twice by the status repeat (at 0 and 1 s); never ok without a sample
    assert receiver.values("sensor") == [0, 0, 0]
    assert receiver.values("probability") == []


# a busy poll longer than the sensor timeout must not delay the watchdog
@pytest.mark.parametrize("busy_poll_s", [0.0, 0.5])
def test_silent_sensor_is_reported_lost_within_its_timeout(tiny_model: TinyModel, receiver: Receiver, busy_poll_s: float) -> None:
    model = load_model(str(tiny_model.folder))
    cfg = _cfg(sensor_timeout_s=0.05, stream={"busy_poll_s": busy_poll_s})
    detector, _ = build_detector(model, cfg)
    src = UdpSource("127.0.0.1", 0, 9)
    runner = Runner(detector, src, OscOut("127.0.0.1", receiver.port), cfg)
    th = _start(runner)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    values = session(seed=1, duration_s=1.0).fbg[tiny_model.channel_names].to_numpy()
    lags = []
    for burst in range(3):
        for i in range(20):
            tx.sendto(packet.encode(i, i, values[i]), src.address)
            time.sleep(0.002)
        last = time.monotonic_ns()
        assert _wait_for(lambda: any(a.endswith("/sensor") and v == 0 and ts > last for ts, a, v in receiver.messages), 2.0)
        lost_at = min(ts for ts, a, v in receiver.messages if a.endswith("/sensor") and v == 0 and ts > last)
        lags.append((lost_at - last) / 1e9)
    runner.stop()
    th.join(3)
    runner.out.close()
    src.close()
    tx.close()
    assert runner.stats.sensor_lost_events == 3
    # not before the timeout, and soon after it (slack for a loaded shared machine)
    assert all(0.045 <= lag <= 0.05 + 0.25 for lag in lags), lags


def test_allow_list_drops_other_senders(tiny_model: TinyModel) -> None:
    src = UdpSource("127.0.0.1", 0, 9, allow_from=["127.0.0.2"])
    v = np.full(9, 1550.0)
    for host in ("127.0.0.1", "127.0.0.2"):
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        tx.bind((host, 0))
        tx.sendto(packet.encode(1, 1, v), src.address)
        tx.close()
    results = [src.receive(1.0) for _ in range(2)]
    src.close()
    assert sorted(results) == [0, 1]
    assert src.drops == {"not_allowed": 1}


def msg(address: str, values: list[Any]) -> bytes:
    """One OSC message datagram, as a sender builds it."""
    from pythonosc.osc_message_builder import OscMessageBuilder

    b = OscMessageBuilder(address)
    for x in values:
        b.add_arg(x)
    return b.build().dgram


def test_osc_source_takes_floats_and_drops_the_rest() -> None:
    src = OscSource("127.0.0.1", 0, 3, address="/contactguard/fbg")
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for d in (
        msg("/contactguard/fbg", [1550.0, 1552.0, 1554.0]),
        msg("/contactguard/other", [1.0, 2.0, 3.0]),
        msg("/contactguard/fbg", [1.0, 2.0]),
        msg("/contactguard/fbg", [1.0, "x", 3.0]),
        b"\x00garbage\xff" * 3,
        # a lost peak is passed on, for the detector to hold as ingest does
        msg("/contactguard/fbg", [1550.0, float("nan"), 1554.0]),
    ):
        tx.sendto(d, src.address)
    results = [src.receive(1.0) for _ in range(6)]
    tx.close()
    src.close()
    assert results == [1, 0, 0, 0, 0, 1]
    assert src.drops == {"wrong_address": 1, "wrong_channels": 1, "bad_type": 1, "garbage": 1}
    assert src.values[0] == 1550.0 and np.isnan(src.values[1])


def test_motor_states_come_as_their_own_messages_and_a_source_without_motors_drops_them() -> None:
    state = [1e-3, -1e-3, 6.5, 3.5]  # positions left, right; tensions left, right
    sent = (
        msg("/contactguard/motors", state),
        msg("/contactguard/motors", state[:3]),
        msg("/contactguard/motors", [1.0, "x", 2.0, 3.0]),
        msg("/contactguard/fbg", [1550.0, 1552.0, 1554.0]),
    )
    results, drops = {}, {}
    for n_motor in (4, 0):
        src = OscSource("127.0.0.1", 0, 3, motor_values=n_motor)
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for d in sent:
            tx.sendto(d, src.address)
        results[n_motor] = [src.receive(1.0) for _ in sent]
        drops[n_motor] = dict(src.drops)
        if n_motor:  # OSC floats are float32
            np.testing.assert_array_equal(src.motor_values, np.float32(state))
            assert src.motor_t_ns <= src.t_ns
        tx.close()
        src.close()
    assert results == {4: [2, 0, 0, 1], 0: [0, 0, 0, 1]}
    assert drops == {4: {"motor_wrong_channels": 1, "motor_bad_type": 1}, 0: {"motor_unused": 3}}

    # over UDP: the CGMO packet beside the FBG packets, on the FBG packets' clock
    udp = {}
    for n_motor in (4, 0):
        src = UdpSource("127.0.0.1", 0, 9, motor_values=n_motor)
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for d in (
            packet.encode(0, 990, np.asarray(state), float64=True, magic=packet.MOTOR_MAGIC),
            packet.encode(1, 995, np.asarray(state[:3]), magic=packet.MOTOR_MAGIC),
            packet.encode(0, 1000, np.full(9, 1550.0)),
        ):
            tx.sendto(d, src.address)
        udp[n_motor] = ([src.receive(1.0) for _ in range(3)], dict(src.drops))
        if n_motor:
            assert list(src.motor_values) == state and src.motor_t_ns == 990 and src.t_ns == 1000
        tx.close()
        src.close()
    assert udp == {4: ([2, 0, 1], {"motor_wrong_channels": 1}), 0: ([0, 0, 1], {"motor_unused": 2})}


def test_probability_sent_is_clamped_and_never_nan(receiver: Receiver) -> None:
    out = OscOut("127.0.0.1", receiver.port)
    for p in (float("nan"), -0.5, 1.7, 0.25):
        out.send("probability", p)
    out.close()
    assert _wait_for(lambda: len(receiver.values("probability")) == 4)
    assert receiver.values("probability") == [0.0, 0.0, 1.0, 0.25]


def test_stream_config_refuses_a_bad_allow_list() -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError):
        StreamConfig(allow_from=["not-an-address"])


def test_live_playback_without_an_audio_stack_says_what_to_do() -> None:
    import importlib.util

    from contactguard.errors import ContactguardError
    from contactguard.online.config import SoundConfig
    from contactguard.online.sound import LivePlayer

    if importlib.util.find_spec("sounddevice") is not None:
        pytest.skip("sounddevice is installed; whether a device exists depends on the machine")
    with pytest.raises(ContactguardError, match="sounddevice"):
        LivePlayer(SoundConfig()).open()


def test_every_declared_osc_message_goes_out_under_its_address_and_type(receiver: Receiver) -> None:
    from contactguard.errors import ConfigError
    from contactguard.online.osc import MESSAGES

    out = OscOut("127.0.0.1", receiver.port)
    for m in MESSAGES:
        out.sender(m.name)(1)
    with pytest.raises(ConfigError, match="not declared"):
        out.sender("volume")
    out.close()
    assert _wait_for(lambda: len(receiver.messages) == len(MESSAGES))
    got = {a: v for _, a, v in receiver.messages}
    assert set(got) == {f"{PREFIX}/{m.name}" for m in MESSAGES}
    for m in MESSAGES:
        assert isinstance(got[f"{PREFIX}/{m.name}"], float if m.tag == "f" else int), m.name
