"""The online loop: one sample in, features, probability, hysteresis, OSC out.

Every per-sample computation is :meth:`Detector.step`, which the live loop
(:class:`Runner`), :func:`replay_trace` (sonify, demo) all call. The OSC
messages are declared in :mod:`contactguard.online.osc`.

The runner starts with the sensor reported lost until the first valid sample:
silence never means safe.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contactguard.decision import Hysteresis, Thresholds
from contactguard.online.config import RunnerConfig, ThresholdsConfig
from contactguard.artifact import ModelArtifact as OnlineModel
from contactguard.online.osc import OscOut
from contactguard.online.predictor import Predictor, select_predictor


class Detector:
    """Raw wavelengths of one sample -> features -> collision probability and state.

    Per-sample features come from ``dataset.features.make_row_transform``
    (the maps of ``make_transform``, without allocating) with the model's
    spec; the temporal ones (``temporal.lags_ms``) from a
    :class:`~contactguard.dataset.temporal.TemporalWindow` kept here, which
    equals ``align``'s batch features on the same samples. :meth:`reset`
    forgets the window and the hysteresis.

    ``kernel``: compute both in one numba call
    (:class:`~contactguard.dataset.kernel.RowKernel`, the same numbers within
    float64 rounding), compiled here, before the first sample; None (default):
    the kernel when numba is importable, else the numpy path; False: the
    numpy path (the reference, and the benchmark's baseline).
    """

    def __init__(self, model: OnlineModel, predictor: Predictor, thresholds: Thresholds, *, kernel: bool | None = None) -> None:
        from contactguard.dataset.features import as_spec, feature_names, make_row_transform, sample_feature_names, temporal_base
        from contactguard.dataset import kernel as feature_kernel
        from contactguard.dataset.temporal import TemporalWindow

        spec = as_spec(model.features)
        self.model = model
        self.predictor = predictor
        self.thresholds = thresholds
        n_all = len(feature_names(spec, model.channel_names))
        self._n_sample = len(sample_feature_names(spec, model.channel_names))
        # float64 here (the predictor's input may be float32): the row align computes
        self._row = np.zeros(n_all)
        self._sample = self._row[: self._n_sample]
        self._transform = make_row_transform(spec, model.channel_names, self._sample)
        self._x = predictor.x
        self._predict = predictor.predict
        self._hyst = Hysteresis(thresholds)
        self._window: TemporalWindow | None = None
        use_kernel = feature_kernel.AVAILABLE if kernel is None else kernel
        self._kernel = feature_kernel.RowKernel(spec, model.channel_names, self._row, self._x) if use_kernel else None
        self._update = None if self._kernel is None else self._kernel.update
        if spec.temporal.enabled and self._kernel is None:
            base = self._sample[temporal_base(spec, model.channel_names)]
            self._window = TemporalWindow(base.size, spec.temporal.lags_ns, spec.temporal.max_gap_ns, self._row[self._n_sample :])
            self._base = base
        self._features = self._row.view()
        self._features.flags.writeable = False
        self.state = False

    def step(self, values: np.ndarray, t_ns: int) -> float:
        """Probability for the sample ``values`` (shape (C,), nm) at device time
        ``t_ns``; updates :attr:`state` and :attr:`features`."""
        if self._update is not None:
            self._update(values, t_ns)  # features, window and the predictor's input
            p = self._predict()
            self.state = self._hyst.step(p, t_ns)
            return p
        self._transform(values)
        if self._window is not None:
            self._window.update(t_ns, self._base)
        self._x[:] = self._row
        p = self._predict()
        self.state = self._hyst.step(p, t_ns)
        return p

    @property
    def features(self) -> np.ndarray:
        """The last sample's feature row (float64, the model's feature order), read-only."""
        return self._features

    def reset(self) -> None:
        self._hyst.reset()
        if self._window is not None:
            self._window.reset()
        if self._kernel is not None:
            self._kernel.reset()
        self._row[:] = 0.0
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
    benchmarks). ``timing``: keep the time of :meth:`Detector.step` per sample
    in ns (features, temporal window, model, hysteresis).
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
        self.step_ns: list[int] = []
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
        step = det.step
        send_p, send_state, send_sensor, send_hb = (out.sender(m) for m in ("probability", "state", "sensor", "heartbeat"))
        trace, timing, on_update = self.trace, self.timing, self.on_update
        tt, tp, ts, step_ns = self.trace_t, self.trace_p, self.trace_state, self.step_ns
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
        send_sensor(0)
        self.ready.set()
        n = 0
        while True:
            now = clock()
            if now >= next_hb:
                send_hb(hb)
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
                send_state(state)
                send_sensor(int(sensor_ok))
                next_status = now + status_ns
            deadline = next_hb if next_hb < next_status else next_status
            if sensor_ok:
                lost_at = last_rx + timeout_ns
                if now >= lost_at:
                    sensor_ok = self.sensor_ok = False
                    send_sensor(0)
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
                    send_sensor(1)
                if timing:
                    t0 = perf()
                    p = step(src.values, src.t_ns)
                    step_ns.append(perf() - t0)
                else:
                    p = step(src.values, src.t_ns)
                s = int(det.state)
                send_p(p)
                if s != state:
                    state = s
                    send_state(s)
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
                    send_sensor(0)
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
