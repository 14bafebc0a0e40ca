"""The online loop: one sample in, features, probability, hysteresis, OSC out.

Every per-sample computation is :meth:`Detector.admit` then
:meth:`Detector.step`: the live loop (:class:`Runner`) and :func:`replay_trace`
(replay, sonify, demo) call nothing else. The OSC
messages are declared in :mod:`contactguard.online.osc`.

The runner starts with the sensor reported lost until the first valid sample:
silence never means safe.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contactguard.decision import Hysteresis, Thresholds
from contactguard.online.config import RunnerConfig, ThresholdsConfig
from contactguard.artifact import ModelArtifact
from contactguard.online.guard import IMPLAUSIBLE, LOST, SampleGuard, plausible_range
from contactguard.online.motors import MotorInput
from contactguard.online.osc import OscOut
from contactguard.online.predictor import Predictor, select_predictor
from contactguard.recordings.config import SourceConfig

# Detector.admit: admitted (<= 0), or dropped (> 0: guard.LOST, guard.IMPLAUSIBLE)
ADMITTED = 0
CLOCK_JUMP = -1
# ingest's default: online and offline hold the same lost peaks
FILL_NAN_MAX_SAMPLES: int = SourceConfig.model_fields["fill_nan_max_samples"].default
# /sensor values
SENSOR_LOST, SENSOR_OK, SENSOR_FAULT = 0, 1, 2


class Detector:
    """Raw wavelengths of one sample -> features -> collision probability and state.

    Per sample, :meth:`admit` then :meth:`step`. :meth:`admit` checks the
    sample (:class:`~contactguard.online.guard.SampleGuard`: lost peaks held
    as ingest holds them, implausible values refused) and its device time: a
    step backwards, or one ahead of the caller's clock by more than
    ``max_clock_jump_ns``, is a clock jump, which starts a new segment
    (:meth:`reset`, the held values kept). :meth:`step` scores
    :attr:`sample`.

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

    def __init__(
        self,
        model: ModelArtifact,
        predictor: Predictor,
        thresholds: Thresholds,
        guard: SampleGuard | None = None,
        max_clock_jump_ns: int = 2_000_000_000,
        *,
        kernel: bool | None = None,
    ) -> None:
        from contactguard.dataset.features import as_spec, feature_names, make_row_transform, sample_feature_names, temporal_base
        from contactguard.dataset import kernel as feature_kernel
        from contactguard.dataset.temporal import TemporalWindow

        spec = as_spec(model.features)
        self.model = model
        self.predictor = predictor
        self.thresholds = thresholds
        self.guard = guard if guard is not None else SampleGuard(len(model.channel_names), None, 0)
        self._guard_admit = self.guard.admit
        self.sample = self.guard.sample
        self.max_clock_jump_ns = int(max_clock_jump_ns)
        self._last_t: int | None = None
        self._last_clock = 0
        self._spec = spec
        n_fbg = len(feature_names(spec, model.channel_names))
        self._n_fbg = n_fbg
        self._n_sample = len(sample_feature_names(spec, model.channel_names))
        # float64 here (the predictor's input may be float32): the row align
        # computes, the FBG features first, then any actuation inputs (the
        # detector's, or with actuation_for regressors only the regressors')
        self._row = np.zeros(len(model.input_columns) if spec.actuation else n_fbg)
        self._sample = self._row[: self._n_sample]
        self._transform = make_row_transform(spec, model.channel_names, self._sample)
        self._x = predictor.x
        self._predict = predictor.predict
        self._hyst = Hysteresis(thresholds)
        self._window: TemporalWindow | None = None
        use_kernel = feature_kernel.AVAILABLE if kernel is None else kernel
        self._kernel = feature_kernel.RowKernel(spec, model.channel_names, self._row[:n_fbg], self._x[:n_fbg]) if use_kernel else None
        self._update = None if self._kernel is None else self._kernel.update
        if spec.temporal.enabled and self._kernel is None:
            base = self._sample[temporal_base(spec, model.channel_names)]
            self._window = TemporalWindow(base.size, spec.temporal.lags_ns, spec.temporal.max_gap_ns, self._row[self._n_sample : n_fbg])
            self._base = base
        # a model with actuation inputs: the motor state (attach_motors), none until attached.
        # needs_motors: the detector reads it (no probability without it);
        # location_needs_motors: only the regressors do (no location or force without it)
        self.needs_motors = spec.detector_actuation
        self.location_needs_motors = spec.regressor_actuation
        self.takes_motors = bool(spec.actuation)
        self.motors: MotorInput | None = None
        self._features = self._row.view()
        self._features.flags.writeable = False
        self.state = False
        # where and how hard (the model's regressors, on the same input buffer):
        # computed only while the state is collision, NaN otherwise
        self.location = float("nan")
        self.force = float("nan")
        self._location = self._force = None
        self.regressor_notes: list[str] = []
        if model.targets:
            from contactguard.online.predictor import select_regressor

            for name in model.targets:
                walk, note = select_regressor(model.onnx_bytes, name, self._x)
                self.regressor_notes.append(note)
                if name == "location":
                    self._location = walk.predict
                elif name == "force":
                    self._force = walk.predict

    def attach_motors(self, motor_names: list[str], where: str) -> MotorInput:
        """The motor input for a stream whose motors are ``motor_names`` (a
        model with actuation inputs; :class:`~contactguard.online.motors.MotorInput`):
        push each motor state to it in time order, before the samples it precedes."""
        self.motors = MotorInput(self._spec, motor_names, self.model.channel_names, self.model.input_columns[self._n_fbg :], where)
        return self.motors

    def _actuation(self, values: np.ndarray, t_ns: int) -> bool:
        # the actuation columns of this sample into the row and the predictor's input
        if self.motors is None or not self.motors.fill(values, t_ns, self._row[self._n_fbg :]):
            return False
        self._x[self._n_fbg :] = self._row[self._n_fbg :]
        return True

    @property
    def has_force(self) -> bool:
        return self._force is not None

    @property
    def has_location(self) -> bool:
        """The model carries a location regressor (the runner sends /location)."""
        return self._location is not None

    def _where(self, values: np.ndarray, t_ns: int) -> None:
        # (after the predictor's input holds this sample's features; the
        # regressors' own inputs, where they have them, are filled here)
        if self.state and (not self.location_needs_motors or self._actuation(values, t_ns)):
            if self._location is not None:
                self.location = self._location()
            if self._force is not None:
                self.force = self._force()
        else:
            self.location = self.force = float("nan")

    def admit(self, values: np.ndarray, t_ns: int, clock_ns: int) -> int:
        """Check one sample (``values`` shape (C,), nm, at device time ``t_ns``;
        ``clock_ns`` the caller's monotonic clock). Returns :data:`ADMITTED`,
        :data:`CLOCK_JUMP` (admitted, a new segment begun) or a reason it was
        dropped, > 0 (:data:`LOST`, :data:`IMPLAUSIBLE`)."""
        code: int = self._guard_admit(values)
        if code:
            return code
        last = self._last_t
        jumped = last is not None and (t_ns < last or (t_ns - last) - (clock_ns - self._last_clock) > self.max_clock_jump_ns)
        if jumped:
            self.reset(keep_held=True)
        self._last_t = t_ns
        self._last_clock = clock_ns
        return CLOCK_JUMP if jumped else ADMITTED

    def step(self, values: np.ndarray, t_ns: int, clock_ns: int | None = None) -> float:
        """Probability for the sample ``values`` (shape (C,), nm; :attr:`sample`
        after :meth:`admit`) at device time ``t_ns``; updates :attr:`state` and
        :attr:`features`. The temporal window runs on device time, as align's;
        the hysteresis's hold times on ``clock_ns`` (the runner's monotonic
        clock), or on ``t_ns`` when None (a recording, as evaluation). While
        the state is collision, :attr:`location` (mm from the base) and
        :attr:`force` (N) hold the model's regressors' values (NaN otherwise,
        without such a regressor, or when regressors that read the motor
        state have none for this sample)."""
        if self._update is not None:
            self._update(values, t_ns)  # features, window and the predictor's input
            if self.needs_motors and not self._actuation(values, t_ns):
                return self._unscored(t_ns, clock_ns)
            p = self._predict()
            self.state = self._hyst.step(p, t_ns if clock_ns is None else clock_ns)
            if self._location is not None:
                self._where(values, t_ns)
            return p
        self._transform(values)
        if self._window is not None:
            self._window.update(t_ns, self._base)
        self._x[: self._n_fbg] = self._row[: self._n_fbg]
        if self.needs_motors and not self._actuation(values, t_ns):
            return self._unscored(t_ns, clock_ns)
        p = self._predict()
        self.state = self._hyst.step(p, t_ns if clock_ns is None else clock_ns)
        if self._location is not None:
            self._where(values, t_ns)
        return p

    def _unscored(self, t_ns: int, clock_ns: int | None) -> float:
        # no motor state for this sample (as align drops it): no probability, the state holds
        p = float("nan")
        self.state = self._hyst.step(p, t_ns if clock_ns is None else clock_ns)
        self.location = self.force = float("nan")
        return p

    @property
    def features(self) -> np.ndarray:
        """The last sample's feature row (float64, the model's feature order), read-only."""
        return self._features

    def reset(self, keep_held: bool = False) -> None:
        """A new segment: hysteresis (state off), temporal window and device
        clock forgotten; the held lost-peak values too unless ``keep_held``."""
        self._hyst.reset()
        if self._window is not None:
            self._window.reset()
        if self._kernel is not None:
            self._kernel.reset()
        self._row[:] = 0.0
        if self.motors is not None and not keep_held:
            self.motors.reset()  # a clock jump keeps it, as it keeps the held peaks: the motors' clock did not jump
        self.state = False
        self.location = self.force = float("nan")
        self._last_t = None
        if not keep_held:
            self.guard.reset()


def resolve_thresholds(model: ModelArtifact, fallback: ThresholdsConfig) -> tuple[Thresholds, str]:
    """The model's own thresholds win; the config's are for a model without them."""
    if model.thresholds is not None:
        return model.thresholds, "the model's"
    return Thresholds(on=fallback.on, off=fallback.off, min_hold_s=fallback.min_hold_s), "runner.thresholds (the model has none)"


def build_detector(model: ModelArtifact, cfg: RunnerConfig, fill_nan_max_samples: int = FILL_NAN_MAX_SAMPLES) -> tuple[Detector, list[str]]:
    """The detector for ``model`` with ``cfg``; lost peaks are held for up to
    ``fill_nan_max_samples`` samples, ingest's ``source.fill_nan_max_samples``."""
    where = model.name
    range_nm = plausible_range(model.meta.wavelength_range_nm, model.channel_names, cfg.plausibility.margin_nm, where)
    guard = SampleGuard(len(model.channel_names), range_nm, fill_nan_max_samples)
    selection = select_predictor(model.onnx_bytes, len(model.input_columns), cfg.predictor)
    thresholds, whose = resolve_thresholds(model, cfg.thresholds)
    notes = [*selection.notes, f"thresholds on={thresholds.on} off={thresholds.off} min_hold_s={thresholds.min_hold_s} ({whose})"]
    if range_nm is None:
        notes.append("plausibility: the model's metadata has no wavelength_range_nm (trained before it was recorded): only infinite values are refused")
    else:
        notes.append(f"plausibility: the training data's wavelength range +- {cfg.plausibility.margin_nm:g} nm per channel")
    notes.append(f"lost peaks held for up to {fill_nan_max_samples} samples (source.fill_nan_max_samples)")
    detector = Detector(model, selection.predictor, thresholds, guard, int(cfg.stream.max_clock_jump_s * 1e9))
    notes += [f"regressor {n}" for n in detector.regressor_notes]
    return detector, notes


@dataclass
class RunStats:
    """The runner's counts, printed as one JSON line however it stops (docs/online.md)."""

    received: int = 0
    dropped: dict[str, int] = field(default_factory=dict)
    seq_missing: int = 0
    duplicates_dropped: int = 0
    reordered_dropped: int = 0
    seq_restarts: int = 0
    lost_peaks_dropped: int = 0
    implausible_dropped: int = 0
    clock_jumps: int = 0
    sensor_lost_events: int = 0
    sensor_fault_events: int = 0
    state_changes: int = 0
    # a model with actuation inputs: motor states taken, and those older than the one held (dropped)
    motor_states: int = 0
    motor_states_stale: int = 0
    motor_missing: int = 0  # admitted samples without a motor state in time: not scored
    osc_sent: int = 0
    osc_send_errors: int = 0
    duration_s: float = 0.0
    ended: str = ""

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["dropped_total"] = sum(self.dropped.values())
        d["duration_s"] = round(self.duration_s, 3)
        return d


class Runner:
    """Drives ``source`` -> ``detector`` -> ``out`` until stopped.

    Every timer (hold times, the sensor watchdog, heartbeat and status) runs
    on the runner's own clock, ``time.monotonic_ns``; a live source's device
    time is only checked (:meth:`Detector.admit`). A replay (a source with
    ``live = False``) is its own clock, as evaluation steps it.

    ``trace``: keep (t_ns, probability, state) of every sample (replay tests,
    benchmarks). ``timing``: keep the time of :meth:`Detector.admit` and
    :meth:`Detector.step` per scored sample in ns (checks, features, temporal
    window, model, hysteresis).
    ``on_update(p, state, sensor_ok)``: called per sample and when the sensor
    is lost or faulty (live audio).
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
        self.fault_after = cfg.plausibility.fault_after_samples
        self.busy_poll_ns = int(cfg.stream.busy_poll_s * 1e9)
        self.motor_poll_ns = int(cfg.stream.motor_poll_s * 1e9)
        self.trace = trace
        self.trace_t: list[int] = []
        self.trace_p: list[float] = []
        self.trace_state: list[int] = []
        self.trace_location: list[float] = []  # mm while the state is on, NaN otherwise
        self.timing = timing
        self.step_ns: list[int] = []
        self.on_update = on_update
        self.sensor = SENSOR_LOST
        self.stop_event = threading.Event()
        self.stats = RunStats()
        self.ready = threading.Event()
        self._start_ns = time.monotonic_ns()

    def stop(self) -> None:
        """Stop at the next heartbeat tick (safe from a signal handler or another thread)."""
        self.stop_event.set()

    def snapshot(self) -> RunStats:
        """:attr:`stats` with the source's and the OSC output's counts as they are now."""
        stats, src, out = self.stats, self.source, self.out
        stats.duration_s = (time.monotonic_ns() - self._start_ns) / 1e9
        stats.received = src.received
        stats.dropped = dict(src.drops)
        stats.seq_missing = getattr(src, "seq_missing", 0)
        stats.duplicates_dropped = getattr(src, "duplicates_dropped", 0)
        stats.reordered_dropped = getattr(src, "reordered_dropped", 0)
        stats.seq_restarts = getattr(src, "seq_restarts", 0)
        stats.osc_sent = out.sent
        stats.osc_send_errors = out.send_errors
        return stats

    def run(self, duration_s: float | None = None, max_samples: int | None = None) -> RunStats:
        """Run until ``stop()``, ``duration_s``, ``max_samples`` or the end of the stream.

        However it ends (an exception such as KeyboardInterrupt included), the
        counts are filled in :attr:`stats` and the sensor is reported lost
        (``/sensor 0``): the silence after is not "safe".
        """
        det, src, out = self.detector, self.source, self.out
        clock = time.monotonic_ns
        perf = time.perf_counter_ns
        admit, step, sample = det.admit, det.step, det.sample
        live = getattr(src, "live", True)
        send_p, send_state, send_sensor, send_hb = (out.sender(m) for m in ("probability", "state", "sensor", "heartbeat"))
        # while the state is collision: where (mm from the base) and, with a force model, how hard (N)
        send_loc = out.sender("location") if det.has_location else None
        send_force = out.sender("force") if det.has_force else None
        tl: list[float] = self.trace_location
        trace, timing, on_update = self.trace, self.timing, self.on_update
        tt, tp, ts, step_ns = self.trace_t, self.trace_p, self.trace_state, self.step_ns
        timeout_ns, hb_ns, status_ns, fault_after = self.timeout_ns, self.heartbeat_ns, self.status_ns, self.fault_after
        receive = src.receive
        # a model with actuation inputs: the source's motor states (receive() == 2) go to the detector
        push_motor = det.motors.push if det.motors is not None else None
        # a replay is its own clock: only a live source is polled
        spin_ns = self.busy_poll_ns if live else 0
        motor_poll_ns = self.motor_poll_ns if live else 0
        motor_poll_end = 0  # after a motor state: poll until then for the sample that follows it
        stats = self.stats
        start = self._start_ns = clock()
        end = start + int(duration_s * 1e9) if duration_s is not None else None
        limit = max_samples if max_samples is not None else -1
        next_hb = next_status = start
        hb = 0
        last_ok = last_any = start  # the last admitted sample, the last sample of any kind
        sensor = SENSOR_LOST
        bad_run = 0  # implausible samples in a row
        state = int(det.state)
        send_sensor(SENSOR_LOST)
        self.ready.set()
        n = 0
        try:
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
                    send_sensor(sensor)
                    next_status = now + status_ns
                deadline = next_hb if next_hb < next_status else next_status
                if sensor != SENSOR_LOST:
                    # ok: lost when no admitted sample came in time; faulty: when none of any kind did
                    lost_at = (last_ok if sensor == SENSOR_OK else last_any) + timeout_ns
                    if now >= lost_at:
                        sensor = self.sensor = SENSOR_LOST
                        send_sensor(SENSOR_LOST)
                        stats.sensor_lost_events += 1
                        if on_update is not None:
                            on_update(0.0, bool(state), False)
                    elif lost_at < deadline:
                        deadline = lost_at
                if spin_ns or motor_poll_end > now:
                    # poll without blocking until spin_end, then block for what is left of the wait
                    spin_end = now + spin_ns if now + spin_ns > motor_poll_end else motor_poll_end
                    if spin_end > deadline:
                        spin_end = deadline
                    r = receive(0.0)
                    while not r and clock() < spin_end:
                        r = receive(0.0)
                    if not r:
                        left = deadline - clock()
                        if left > 0:
                            r = receive(left / 1e9)
                else:
                    r = receive((deadline - now) / 1e9)
                if r == 1:
                    now = last_any = clock()
                    if timing:
                        t0 = perf()
                    t_ns = src.t_ns
                    code = admit(src.values, t_ns, now if live else t_ns)
                    if code > 0:
                        if code == IMPLAUSIBLE:
                            stats.implausible_dropped += 1
                            bad_run += 1
                            if bad_run >= fault_after and sensor != SENSOR_FAULT:
                                sensor = self.sensor = SENSOR_FAULT
                                send_sensor(SENSOR_FAULT)
                                stats.sensor_fault_events += 1
                                if on_update is not None:
                                    on_update(0.0, bool(state), False)
                        elif code == LOST:
                            stats.lost_peaks_dropped += 1
                        continue
                    bad_run = 0
                    if code == CLOCK_JUMP:
                        # a new segment: the sound engine hears the fault, then the sensor ok again
                        stats.clock_jumps += 1
                        send_sensor(SENSOR_FAULT)
                        sensor = SENSOR_FAULT
                    p = step(sample, t_ns, now if live else None)
                    if timing:
                        step_ns.append(perf() - t0)
                    if p != p:
                        # no motor state for it (a model with actuation inputs): no probability,
                        # and no valid sample, so a hole in the motor states ends as the sensor lost
                        stats.motor_missing += 1
                        continue
                    last_ok = now
                    if sensor != SENSOR_OK:
                        sensor = self.sensor = SENSOR_OK
                        send_sensor(SENSOR_OK)
                    s = int(det.state)
                    send_p(p)
                    if s != state:
                        state = s
                        send_state(s)
                        stats.state_changes += 1
                    if s and send_loc is not None and det.location == det.location:
                        # (NaN: regressors that read the motor state had none for this sample)
                        send_loc(det.location)
                        if send_force is not None:
                            send_force(det.force)
                    if trace:
                        tt.append(t_ns)
                        tp.append(p)
                        ts.append(s)
                        tl.append(det.location)
                    if on_update is not None:
                        on_update(p, bool(s), True)
                    n += 1
                    if n == limit:
                        stats.ended = "max_samples"
                        break
                elif r == 2:
                    if push_motor is not None and push_motor(src.motor_t_ns, src.motor_values):
                        stats.motor_states += 1
                    else:
                        stats.motor_states_stale += 1
                    if motor_poll_ns:
                        motor_poll_end = clock() + motor_poll_ns
                elif r < 0:
                    stats.ended = "end of stream"
                    break
        finally:
            # nothing more will come: say so, so that the silence after is not "safe"
            if sensor != SENSOR_LOST:
                self.sensor = SENSOR_LOST
                send_sensor(SENSOR_LOST)
                if on_update is not None:
                    on_update(0.0, bool(state), False)
            det.state = bool(state)
            self.snapshot()
        return stats

    def trace_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (
            np.asarray(self.trace_t, dtype=np.int64),
            np.asarray(self.trace_p, dtype=np.float64),
            np.asarray(self.trace_state, dtype=np.int8),
        )


def replay_trace(detector: Detector, session: Any) -> Any:
    """A recorded session through ``detector`` as fast as possible, as the runner
    replays it (lost peaks held or dropped, implausible samples dropped, the
    recording its own clock): a :class:`~contactguard.online.sound.Trace`."""
    from contactguard.online.sound import Trace
    from contactguard.online.sources import ReplaySource

    detector.reset()
    # a model with actuation inputs: the recording's motor topic, each state before the samples it precedes
    from contactguard.online.motors import replays_motors

    motors = None
    if replays_motors(detector.needs_motors, detector.takes_motors, session):
        where = f"model {detector.model.uri}, recording of session {session.meta.session_id}"
        motors = detector.attach_motors(list(session.meta.motor_names), where)
    src = ReplaySource(session, speed=0, motors=motors is not None)
    t: list[int] = []
    p: list[float] = []
    s: list[int] = []
    loc: list[float] = []
    while (r := src.receive(0.0)) >= 0:
        if r == 2:
            motors.push(src.motor_t_ns, src.motor_values)  # type: ignore[union-attr]
        elif r and detector.admit(src.values, src.t_ns, src.t_ns) <= 0:
            prob = detector.step(detector.sample, src.t_ns)
            if detector.needs_motors and prob != prob:
                continue  # no motor state for it: not a valid sample (past the timeout the sound says lost, never safe)
            p.append(prob)
            t.append(src.t_ns)
            s.append(int(detector.state))
            loc.append(detector.location)
    all_t = session.fbg["t_ns"].to_numpy(dtype=np.int64)
    return Trace(
        np.asarray(t, dtype=np.int64), np.asarray(p), np.asarray(s, dtype=np.int8),
        int(all_t[0]) if len(all_t) else 0, int(all_t[-1]) if len(all_t) else 0,
        np.asarray(loc) if detector.has_location else None,
    )
