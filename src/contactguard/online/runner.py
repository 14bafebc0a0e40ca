"""The online loop: one sample in, features, probability, hysteresis, OSC out.

OSC messages (plain, no bundles), under ``runner.osc.prefix``:

``/probability ,f``  every sample, in [0, 1], never NaN
``/state ,i``        1 collision / 0 none: on every change and every ``status_repeat_s``
``/sensor ,i``       1 ok / 0 lost (silent longer than ``sensor_timeout_s``): on change and every ``status_repeat_s``
``/heartbeat ,i``    a counter, ``heartbeat_hz`` times a second

The runner starts with the sensor reported lost until the first valid sample:
silence never means safe.
"""

from __future__ import annotations

import ipaddress
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contactguard.decision import Hysteresis, Thresholds
from contactguard.errors import ConfigError
from contactguard.online.config import RunnerConfig, ThresholdsConfig
from contactguard.artifact import ModelArtifact as OnlineModel
from contactguard.online.predictor import Predictor, select_predictor


class Detector:
    """Raw wavelengths of one sample -> collision probability and state.

    Features come from ``dataset.features.make_transform`` with the model's
    spec, so the runner computes exactly what the model was trained on.
    """

    def __init__(self, model: OnlineModel, predictor: Predictor, thresholds: Thresholds) -> None:
        from contactguard.dataset.features import make_transform

        self.model = model
        self.predictor = predictor
        self.thresholds = thresholds
        self._transform = make_transform(model.features, model.channel_names)
        self._x = predictor.x
        self._predict = predictor.predict
        self._hyst = Hysteresis(thresholds)
        self.state = False

    def step(self, values: np.ndarray, t_ns: int) -> float:
        """Probability for the sample ``values`` (shape (C,), nm) at device time
        ``t_ns``; updates :attr:`state`."""
        self._x[:] = self._transform(values)[0]
        p = self._predict()
        self.state = self._hyst.step(p, t_ns)
        return p

    def reset(self) -> None:
        self._hyst.reset()
        self.state = False


def resolve_thresholds(model: OnlineModel, fallback: ThresholdsConfig) -> tuple[Thresholds, str]:
    """The model's own thresholds win; the config's are for a model without them."""
    if model.thresholds is not None:
        return model.thresholds, "the model's"
    return Thresholds(on=fallback.on, off=fallback.off, min_hold_s=fallback.min_hold_s), "runner.thresholds (the model has none)"


def build_detector(model: OnlineModel, cfg: RunnerConfig) -> tuple[Detector, list[str]]:
    selection = select_predictor(model.onnx_bytes, len(model.feature_columns), cfg.predictor)
    thresholds, whose = resolve_thresholds(model, cfg.thresholds)
    notes = [*selection.notes, f"thresholds on={thresholds.on} off={thresholds.off} min_hold_s={thresholds.min_hold_s} ({whose})"]
    return Detector(model, selection.predictor, thresholds), notes


class OscOut:
    """Plain OSC messages over UDP. Each message is built once with python-osc;
    a send patches its 4 argument bytes and sends (no allocation)."""

    def __init__(self, host: str, port: int, prefix: str = "/contactguard") -> None:
        from pythonosc.osc_message_builder import OscMessageBuilder

        try:
            family = socket.AF_INET6 if ipaddress.ip_address(host).version == 6 else socket.AF_INET
        except ValueError:
            raise ConfigError(f"runner.osc.host: {host!r} is not an IP address; use one, e.g. 127.0.0.1") from None
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        self.destination = (host, port)
        self.send_errors = 0
        self.sent = 0

        def template(name: str, tag: str, value: float | int) -> bytearray:
            b = OscMessageBuilder(f"{prefix}/{name}")
            b.add_arg(value, tag)
            return bytearray(b.build().dgram)

        self._prob = template("probability", "f", 0.0)
        self._state = template("state", "i", 0)
        self._sensor = template("sensor", "i", 0)
        self._heartbeat = template("heartbeat", "i", 0)
        self._pack_f = struct.Struct(">f").pack_into
        self._pack_i = struct.Struct(">i").pack_into

    def _send(self, msg: bytearray) -> None:
        try:
            self.sock.sendto(msg, self.destination)
            self.sent += 1
        except OSError:  # nobody listening yet, buffer full: the next message tries again
            self.send_errors += 1

    def probability(self, p: float) -> None:
        if not p >= 0.0:  # negative or NaN
            p = 0.0
        elif p > 1.0:
            p = 1.0
        msg = self._prob
        self._pack_f(msg, len(msg) - 4, p)
        self._send(msg)

    def state(self, on: int) -> None:
        self._pack_i(self._state, len(self._state) - 4, on)
        self._send(self._state)

    def sensor(self, ok: int) -> None:
        self._pack_i(self._sensor, len(self._sensor) - 4, ok)
        self._send(self._sensor)

    def heartbeat(self, n: int) -> None:
        self._pack_i(self._heartbeat, len(self._heartbeat) - 4, n & 0x7FFFFFFF)
        self._send(self._heartbeat)

    def close(self) -> None:
        self.sock.close()


@dataclass
class RunStats:
    received: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    sensor_lost_events: int = 0
    state_changes: int = 0
    osc_sent: int = 0
    osc_send_errors: int = 0
    duration_s: float = 0.0
    seq_missing: int = 0
    ended: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "received": self.received,
            "dropped": dict(self.dropped),
            "dropped_total": sum(self.dropped.values()),
            "seq_missing": self.seq_missing,
            "sensor_lost_events": self.sensor_lost_events,
            "state_changes": self.state_changes,
            "osc_sent": self.osc_sent,
            "osc_send_errors": self.osc_send_errors,
            "duration_s": round(self.duration_s, 3),
            "ended": self.ended,
        }


class Runner:
    """Drives ``source`` -> ``detector`` -> ``out`` until stopped.

    ``trace``: keep (t_ns, probability, state) of every sample (replay tests,
    benchmarks). ``timing``: keep the predictor's time per sample in ns.
    ``on_update(p, state, sensor_ok)``: called per sample and on sensor loss
    (live audio).
    """

    def __init__(
        self,
        detector: Detector,
        source: Any,
        out: OscOut,
        cfg: RunnerConfig,
        *,
        trace: bool = False,
        timing: bool = False,
        on_update: Callable[[float, bool, bool], None] | None = None,
    ) -> None:
        self.detector = detector
        self.source = source
        self.out = out
        self.timeout_ns = int(cfg.sensor_timeout_s * 1e9)
        self.heartbeat_ns = int(1e9 / cfg.heartbeat_hz)
        self.status_ns = int(cfg.status_repeat_s * 1e9)
        self.trace = trace
        self.trace_t: list[int] = []
        self.trace_p: list[float] = []
        self.trace_state: list[int] = []
        self.timing = timing
        self.model_ns: list[int] = []
        self.on_update = on_update
        self.sensor_ok = False
        self.stop_event = threading.Event()
        self.stats = RunStats()
        self.ready = threading.Event()

    def stop(self) -> None:
        self.stop_event.set()

    def run(self, duration_s: float | None = None, max_samples: int | None = None) -> RunStats:
        """Run until ``stop()``, ``duration_s``, ``max_samples`` or the end of the stream."""
        det, src, out = self.detector, self.source, self.out
        clock = time.monotonic_ns
        perf = time.perf_counter_ns
        transform, x, predict, hyst_step = det._transform, det._x, det._predict, det._hyst.step
        trace, timing, on_update = self.trace, self.timing, self.on_update
        tt, tp, ts, model_ns = self.trace_t, self.trace_p, self.trace_state, self.model_ns
        timeout_ns, hb_ns, status_ns = self.timeout_ns, self.heartbeat_ns, self.status_ns
        stats = self.stats
        start = clock()
        end = start + int(duration_s * 1e9) if duration_s is not None else None
        limit = max_samples if max_samples is not None else -1
        next_hb = next_status = start
        hb = 0
        last_rx = start
        sensor_ok = False
        state = int(det.state)
        out.sensor(0)
        self.ready.set()
        n = 0
        while True:
            now = clock()
            if now >= next_hb:
                out.heartbeat(hb)
                hb += 1
                next_hb += hb_ns
                if next_hb <= now:
                    next_hb = now + hb_ns
                if self.stop_event.is_set():
                    stats.ended = "stopped"
                    break
                if end is not None and now >= end:
                    stats.ended = "duration"
                    break
            if now >= next_status:
                out.state(state)
                out.sensor(int(sensor_ok))
                next_status = now + status_ns
            deadline = next_hb if next_hb < next_status else next_status
            if sensor_ok:
                lost_at = last_rx + timeout_ns
                if now >= lost_at:
                    sensor_ok = self.sensor_ok = False
                    out.sensor(0)
                    stats.sensor_lost_events += 1
                    if on_update is not None:
                        on_update(0.0, bool(state), False)
                elif lost_at < deadline:
                    deadline = lost_at
            r = src.receive((deadline - now) / 1e9)
            if r == 1:
                last_rx = clock()
                if not sensor_ok:
                    sensor_ok = self.sensor_ok = True
                    out.sensor(1)
                x[:] = transform(src.values)[0]
                if timing:
                    t0 = perf()
                    p = predict()
                    model_ns.append(perf() - t0)
                else:
                    p = predict()
                s = int(hyst_step(p, src.t_ns))
                out.probability(p)
                if s != state:
                    state = s
                    out.state(s)
                    stats.state_changes += 1
                if trace:
                    tt.append(src.t_ns)
                    tp.append(p)
                    ts.append(s)
                if on_update is not None:
                    on_update(p, bool(s), True)
                n += 1
                if n == limit:
                    stats.ended = "max_samples"
                    break
            elif r < 0:
                stats.ended = "end of stream"
                # nothing more will come: say so, so that the silence after is not "safe"
                if sensor_ok:
                    sensor_ok = self.sensor_ok = False
                    out.sensor(0)
                    if on_update is not None:
                        on_update(0.0, bool(state), False)
                break
        det.state = bool(state)
        stats.duration_s = (clock() - start) / 1e9
        stats.received = src.received
        stats.dropped = dict(src.drops)
        stats.seq_missing = getattr(src, "seq_missing", 0)
        stats.osc_sent = out.sent
        stats.osc_send_errors = out.send_errors
        return stats

    def trace_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (
            np.asarray(self.trace_t, dtype=np.int64),
            np.asarray(self.trace_p, dtype=np.float64),
            np.asarray(self.trace_state, dtype=np.int8),
        )



def replay_trace(detector: Detector, session: Any) -> Any:
    """A recorded session through ``detector`` as fast as possible, as the runner
    would see it live (NaN samples dropped): a :class:`~contactguard.online.sound.Trace`."""
    from contactguard.online.sound import Trace
    from contactguard.online.sources import ReplaySource

    src = ReplaySource(session, speed=0)
    detector.reset()
    t: list[int] = []
    p: list[float] = []
    s: list[int] = []
    while (r := src.receive(0.0)) >= 0:
        if r:
            p.append(detector.step(src.values, src.t_ns))
            t.append(src.t_ns)
            s.append(int(detector.state))
    all_t = session.fbg["t_ns"].to_numpy(dtype=np.int64)
    return Trace(
        np.asarray(t, dtype=np.int64), np.asarray(p), np.asarray(s, dtype=np.int8),
        int(all_t[0]) if len(all_t) else 0, int(all_t[-1]) if len(all_t) else 0,
    )
