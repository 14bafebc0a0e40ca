"""Faults that must never silence an alarm (issue 14, docs/online.md *Faults*):
a device clock that jumps, implausible readings, lost peaks, duplicated and
reordered packets. Each is replayed on loopback through a live runner."""

from __future__ import annotations

import socket
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from contactguard.artifact import load as load_model
from contactguard.online import packet
from contactguard.online.osc import OscOut
from contactguard.online.runner import Runner, build_detector
from contactguard.online.sources import ReplaySource, UdpSource
from online.conftest import TinyModel, session, write_model_folder
from online.test_runner import Receiver, _cfg, _start, _wait_for, ingest_filled

MS = 1_000_000


@pytest.fixture()
def receiver() -> Any:
    r = Receiver()
    yield r
    r.close()


@pytest.fixture(scope="module")
def samples(tiny_model: TinyModel) -> dict[str, np.ndarray]:
    """One sample the tiny model scores above 0.95 and one below 0.05."""
    raw = session(seed=5, duration_s=6.0).fbg[tiny_model.channel_names].to_numpy()
    p = tiny_model.batch_probabilities(raw)
    assert p.max() > 0.95 and p.min() < 0.05
    return {"high": raw[int(np.argmax(p))], "low": raw[int(np.argmin(p))]}


@pytest.fixture(scope="module")
def ranged_model(tiny_model: TinyModel, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The tiny model with the wavelength range its training sessions saw in its metadata."""
    w = np.concatenate([session(seed=k, duration_s=10.0).fbg[tiny_model.channel_names].to_numpy() for k in range(3)])
    rng = {"min": np.nanmin(w, axis=0).tolist(), "max": np.nanmax(w, axis=0).tolist()}
    folder = tmp_path_factory.mktemp("ranged") / "sklearn_gbm"
    return write_model_folder(folder, tiny_model.clf, tiny_model.onnx_bytes, tiny_model.channel_names, tiny_model.spec, wavelength_range_nm=rng)


def _fault_then_ok(sensor: list[int]) -> bool:
    """/sensor 2 was sent, and the next other value was 1 (the status repeat may send 2 again between)."""
    if 2 not in sensor:
        return False
    return next((v for v in sensor[sensor.index(2) :] if v != 2), None) == 1


class Live:
    """A runner on a UDP port in a thread, and a sender paced like an interrogator."""

    def __init__(self, model_dir: Path, receiver: Receiver, **cfg: Any) -> None:
        self.cfg = _cfg(**cfg)
        self.detector, self.notes = build_detector(load_model(str(model_dir)), self.cfg)
        self.src = UdpSource("127.0.0.1", 0, 9)
        self.runner = Runner(self.detector, self.src, OscOut("127.0.0.1", receiver.port), self.cfg)
        self.thread = _start(self.runner, 30.0)
        self.tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.seq = 0
        self.t0 = time.monotonic_ns()
        self.sent_s = 0.0  # device seconds sent so far: the pace

    def send(self, values: np.ndarray, t_ns: int, seq: int | None = None) -> None:
        self.tx.sendto(packet.encode(self.seq if seq is None else seq, t_ns, values), self.src.address)
        self.seq += 1

    def stream(self, values: np.ndarray, t0_ns: int, seconds: float, rate_hz: int = 1000) -> int:
        """``seconds`` of ``values`` at ``rate_hz`` from device time ``t0_ns``, in real time; the next t_ns."""
        n = round(seconds * rate_hz)
        for i in range(n):
            self.send(values, t0_ns + i * (1_000_000_000 // rate_hz))
            if i % 10 == 9:
                self.sent_s += 10 / rate_hz
                time.sleep(max(0.0, self.sent_s - (time.monotonic_ns() - self.t0) / 1e9))
        return t0_ns + n * (1_000_000_000 // rate_hz)

    def stop(self) -> Any:
        time.sleep(0.1)
        self.runner.stop()
        self.thread.join(5)
        self.runner.out.close()
        self.src.close()
        self.tx.close()
        return self.runner.stats


def test_an_interrogator_clock_reset_lets_the_state_return_to_off(tiny_model: TinyModel, samples: dict[str, np.ndarray], receiver: Receiver) -> None:
    """Given 1 s of high probability at t = 1000 s, when the device clock
    restarts at 0 with 3 s of low probability, then /state returns to 0 at
    once, the jump is counted, and /sensor says so."""
    live = Live(tiny_model.folder, receiver)
    live.stream(samples["high"], 1000 * 1000 * MS, 1.0)
    assert _wait_for(lambda: receiver.values("state")[-1:] == [1], 2.0)
    reset_at = time.monotonic_ns()
    live.stream(samples["low"], 0, 3.0)
    stats = live.stop()
    off = [ts for ts, a, v in receiver.messages if a.endswith("/state") and v == 0 and ts > reset_at]
    assert off and (off[0] - reset_at) / 1e9 < 0.5  # the hold runs on the runner's clock, not the device's
    assert receiver.values("state")[-1] == 0 and live.detector.state is False
    assert stats.clock_jumps == 1 and stats.state_changes == 2
    sensor = [v for ts, a, v in receiver.messages if a.endswith("/sensor") and ts > reset_at]
    assert _fault_then_ok(sensor)  # the fault, then the new segment's first sample


def test_one_packet_far_in_the_future_does_not_hide_the_collision(tiny_model: TinyModel, samples: dict[str, np.ndarray], receiver: Receiver) -> None:
    """Given a normal stream, when one packet says t_ns = 2^62 and 2 s of
    probability > 0.95 follow on the normal clock, then the collision is
    signalled (/state 1) and both jumps (there and back) are counted."""
    live = Live(tiny_model.folder, receiver)
    t = live.stream(samples["low"], 5_000 * MS, 0.2)
    live.send(samples["high"], 2**62)
    jumped_at = time.monotonic_ns()
    live.stream(samples["high"], t + MS, 2.0)
    stats = live.stop()
    on = [ts for ts, a, v in receiver.messages if a.endswith("/state") and v == 1]
    assert on and (on[0] - jumped_at) / 1e9 < 0.5
    assert stats.state_changes >= 1 and stats.clock_jumps == 2
    assert stats.received == 200 + 1 + 2000


def test_implausible_readings_are_dropped_and_a_run_of_them_reports_the_sensor_faulty(
    tiny_model: TinyModel, ranged_model: Path, samples: dict[str, np.ndarray], receiver: Receiver
) -> None:
    """Given a model that knows its training data's wavelength range, all-zero,
    1e6 nm and infinite samples are never scored; 10 in a row (the default
    fault_after_samples) send /sensor 2 until a plausible sample returns."""
    live = Live(ranged_model, receiver, sensor_timeout_s=1.0)
    assert any("training data's wavelength range +- 2 nm" in n for n in live.notes)
    ok = samples["low"]
    t = live.stream(ok, 0, 0.02)
    for k in range(3):  # a short run: dropped, the sensor stays ok
        live.send(np.zeros(9), t + k * MS)
    t = live.stream(ok, t + 3 * MS, 0.02)
    bad = [np.full(9, 1e6)] * 8 + [np.r_[ok[:8], np.inf]] * 4
    for k, v in enumerate(bad):
        live.send(v, t + k * MS)
    assert _wait_for(lambda: 2 in receiver.values("sensor"), 2.0)
    live.stream(ok, t + len(bad) * MS, 0.02)
    stats = live.stop()
    assert stats.implausible_dropped == 3 + len(bad) and stats.sensor_fault_events == 1
    assert len(receiver.values("probability")) == stats.received - stats.implausible_dropped == 60
    # the stop's /sensor 0 is the last datagram: wait until the receiver has read it
    assert _wait_for(lambda: receiver.values("sensor")[-1:] == [0], 2.0)
    assert _fault_then_ok(receiver.values("sensor"))
    assert stats.received == 60 + 3 + len(bad)


def test_a_model_without_a_range_runs_without_the_check_and_says_so(tiny_model: TinyModel) -> None:
    """An older model (no wavelength_range_nm) is refused nothing but infinity, with a note."""
    detector, notes = build_detector(load_model(str(tiny_model.folder)), _cfg())
    assert any("no wavelength_range_nm" in n for n in notes)
    assert detector.admit(np.full(9, 1e6), 0, 0) == 0
    assert detector.admit(np.r_[np.full(8, 1550.0), -np.inf], MS, MS) > 0


def test_lost_peaks_are_held_as_ingest_holds_them_and_longer_runs_dropped(tiny_model: TinyModel, receiver: Receiver) -> None:
    """Given lost peaks at the start (nothing to hold), a run of 3 and a run of
    8, the runner holds the last value for up to source.fill_nan_max_samples
    (5) samples and drops the rest, counted: the probabilities are batch
    prediction's on the same held wavelengths."""
    s = session(seed=21, duration_s=2.0)
    channel = tiny_model.channel_names[1]
    lost = [0, 1, *range(50, 53), *range(100, 108)]
    s.fbg.loc[lost, channel] = np.nan
    model = load_model(str(tiny_model.folder))
    cfg = _cfg()
    detector, notes = build_detector(model, cfg)
    assert "lost peaks held for up to 5 samples (source.fill_nan_max_samples)" in notes
    runner = Runner(detector, ReplaySource(s, speed=0), OscOut("127.0.0.1", receiver.port), cfg, trace=True)
    stats = runner.run(duration_s=20)
    runner.out.close()
    dropped = [0, 1, 105, 106, 107]
    assert stats.lost_peaks_dropped == len(dropped) and stats.received == len(s.fbg)
    t, p, _ = runner.trace_arrays()
    kept = np.setdiff1d(np.arange(len(s.fbg)), dropped)
    np.testing.assert_array_equal(t, s.fbg["t_ns"].to_numpy()[kept])
    held = ingest_filled(s.fbg, tiny_model.channel_names, max_run=8)[kept]
    assert np.abs(p - tiny_model.batch_probabilities(held)).max() <= 1e-6


def test_duplicate_and_reordered_packets_are_dropped_and_a_restarted_sender_followed() -> None:
    src = UdpSource("127.0.0.1", 0, 9)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    v = np.full(9, 1550.0)
    # 10, 11, 11 (duplicate), 13, 12 (late), 14, then the sender restarts at 0
    sent = [10, 11, 11, 13, 12, 14, 0, 1, 2, 3]
    for seq in sent:
        tx.sendto(packet.encode(seq, seq * MS, v), src.address)
    got = [src.receive(1.0) for _ in sent]
    tx.close()
    src.close()
    assert got == [1, 1, 0, 1, 0, 1, 0, 0, 1, 1]
    assert src.duplicates_dropped == 1 and src.reordered_dropped == 1 + 2 and src.seq_restarts == 1
    assert src.seq_missing == 1 and src.seq == 3 and src.received == 6


def test_the_hysteresis_still_steps_on_device_time_for_evaluation(tiny_model: TinyModel) -> None:
    """Offline (no clock given) the hold runs on t_ns, as evaluation's apply_hysteresis."""
    from contactguard.decision import apply_hysteresis

    detector, _ = build_detector(load_model(str(tiny_model.folder)), _cfg())
    s = session(seed=3, duration_s=4.0)
    raw = s.fbg[tiny_model.channel_names].to_numpy()
    t = s.fbg["t_ns"].to_numpy()
    states = []
    for row, ti in zip(raw, t, strict=True):
        assert detector.admit(row, int(ti), int(ti)) == 0
        detector.step(detector.sample, int(ti))
        states.append(detector.state)
    expected = apply_hysteresis(tiny_model.batch_probabilities(raw), t, detector.thresholds)
    np.testing.assert_array_equal(np.asarray(states, dtype=np.int8), expected)
    assert 0 < expected.sum() < len(expected)
