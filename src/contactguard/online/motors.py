"""The motor state a model with actuation inputs needs, per sample, as align merges it.

A model trained with ``align.features.actuation`` on reads, after its FBG
features, the latest motor state at or before each sample within
``actuation_tolerance_s`` (``dataset.actuation.merge_actuation``, a backward
``merge_asof``): :class:`MotorInput` keeps the latest state pushed to it and
fills those columns for one sample the same way (``cable_residual`` from the
sample's own bending and the map stored in the model's spec). A sample
without such a state is not scored (``Detector.step`` returns NaN and the
state holds; the runner and the replay leave it out, so a long hole sounds
as the sensor lost), as align drops it from the dataset.

A motor state is one row of numbers, every motor's position then every
motor's tension (``dataset.actuation.state_columns``): what the recording's
motor topic holds, what a replay interleaves with its samples, and what the
live sources take (the ``CGMO`` packet beside the FBG packets over UDP, or
``runner.stream.osc_motor_address`` over OSC; docs/online.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numba import njit

from contactguard.dataset.actuation import CABLE_INPUTS, actuation_map, actuation_names, bending_maps, bending_names, cable_design, merged_names, state_columns
from contactguard.dataset.config import FeatureSpec
from contactguard.errors import ModelError


class MotorInput:
    """The actuation columns of ``spec`` for one sample at a time.

    ``motor_names``: the stream's motors (a recording's, in recorded order;
    live, ``runner.stream.motor_names``);
    ``expected``: the model's actuation feature columns (its
    ``feature_columns`` after the FBG features), which the recording's motors
    must give; ``where`` names the model and the stream in a refusal."""

    def __init__(self, spec: FeatureSpec, motor_names: Sequence[str], channel_names: Sequence[str], expected: Sequence[str], where: str) -> None:
        names = actuation_names(spec, motor_names, channel_names)
        if names != list(expected):
            raise ModelError(
                f"{where}: the model's actuation inputs are {list(expected)} but the motors {list(motor_names)} give {names}; "
                "feed it the motors of the rig it was trained on (a recording's motor topic; live, runner.stream.motor_names)"
            )
        self.columns = merged_names(spec, motor_names)
        # what a motor message carries, and the map from it to the merged columns
        self.state_names = state_columns(motor_names)
        full = actuation_map(spec, motor_names, where)
        # only the state's numbers some column uses (a lost reading of another one is no loss, as in align)
        self._used = np.flatnonzero((full != 0).any(axis=0))
        self._map = np.ascontiguousarray(full[:, self._used])
        self._tol_ns = int(round(spec.actuation_tolerance_s * 1e9))
        self._t: int | None = None
        self._v = np.full(len(self.columns), np.nan)
        self._complete = False
        # per signal: (kind, width in the output, width in the merged state)
        self._layout: list[tuple[str, int, int]] = []
        for signal in spec.actuation_signals:
            width = len(actuation_names(FeatureSpec(actuation=True, actuation_signals=(signal,)), motor_names, channel_names))
            self._layout.append(("cable", width, len(CABLE_INPUTS)) if signal == "cable_residual" else ("copy", width, width))
        self._cable = None
        if spec.cable_residual:
            if spec.cable_model is None:
                raise ModelError(f"{where}: the model's spec has cable_residual without its fitted cable_model; retrain it (align fits the map)")
            self._cable = np.asarray(spec.cable_model, dtype=np.float64)
            self._cable_map = spec.cable_map
            self._m, self._inv_ref = bending_maps(spec, channel_names)  # the bending spec's maps, as align's
            self._log_w = np.zeros(len(channel_names))
            self._free = np.zeros(self._m.shape[1])
            if self._m.shape[1] != len(bending_names(channel_names)):
                raise ModelError(f"{where}: the cable map's bending has {self._m.shape[1]} components, the channels {len(bending_names(channel_names))}")
            # where the cable inputs sit in the merged state
            self._cable_at = sum(used for kind, _, used in self._layout[: [kind for kind, _, _ in self._layout].index("cable")])

    def push(self, t_ns: int, state: np.ndarray) -> bool:
        """The motor state ``state`` (:attr:`state_names` order) at device time
        ``t_ns``; the latest wins. False (nothing kept) for a state older than
        the one held: a reordered message must not replace a newer state."""
        if self._t is not None and t_ns < self._t:
            return False
        self._t = int(t_ns)
        np.dot(self._map, np.asarray(state, dtype=np.float64)[self._used], out=self._v)
        self._complete = bool(np.isfinite(self._v).all())  # once per state, not per sample
        if self._cable is not None:
            # the bending the cables alone give, once per state (cable_design @ cable_model)
            k = self._cable_at
            np.dot(cable_design(self._v[None, k : k + len(CABLE_INPUTS)], self._cable_map)[0], self._cable, out=self._free)
        return True

    def reset(self) -> None:
        self._t = None

    def fill(self, wavelength_nm: np.ndarray, t_ns: int, out: np.ndarray) -> bool:
        """The actuation columns of the sample at ``t_ns`` into ``out``; False
        (``out`` untouched) when no state at or before it is within the
        tolerance, or the latest lacks a chosen signal."""
        if self._t is None or t_ns < self._t or t_ns - self._t > self._tol_ns or not self._complete:
            return False
        j = k = 0
        for kind, width, used in self._layout:
            if kind == "copy":
                out[j : j + width] = self._v[k : k + width]
            else:
                _cable_columns(wavelength_nm, self._inv_ref, self._m, self._free, self._log_w, out, j)
            j += width
            k += used
        return True


def recorded_states(session: Any, where: str) -> tuple[np.ndarray, np.ndarray]:
    """A recording's motor topic as ``(t_ns, states)`` in time order, each
    state in :func:`~contactguard.dataset.actuation.state_columns` order (what
    :meth:`MotorInput.push` takes); ``where`` names the recording."""
    motors = session.motors
    if motors is None or motors.empty:
        raise ModelError(f"{where} has no motor state (/cm/motors/state) but the model needs actuation inputs; replay a recording with its motors")
    names = state_columns(session.meta.motor_names)
    missing = [c for c in names if c not in motors.columns]
    if missing:
        raise ModelError(f"{where}: its motor state lacks {', '.join(missing)} for its motors {list(session.meta.motor_names)}; re-record or re-export it")
    motors = motors.sort_values("t_ns", kind="stable")
    return motors["t_ns"].to_numpy(np.int64), np.ascontiguousarray(motors[names].to_numpy(np.float64))


def replays_motors(needs: bool, takes: bool, session: Any) -> bool:
    """Whether a replay plays ``session``'s motor topic: when the model takes the
    motor state and its detector ``needs`` it (a recording without one is then
    refused, :func:`recorded_states`), or only its regressors do and the
    recording has one (without, the alarm replays with no location)."""
    return takes and (needs or (session.motors is not None and not session.motors.empty))


@njit(cache=True)
def _cable_columns(w, inv_ref, m, free, log_w, out, j):  # noqa: ANN001, ANN202 (numba types)
    """dataset.actuation.cable_residuals for one sample, in one call: the
    bending vectors ``ln(w / ref) @ m`` (ppm: ``m`` carries the 1e6) less the cables' share ``free``,
    into ``out[j:]`` as residuals, their profile (over the norm + 1 ppm) and the norm."""
    c, b = m.shape
    for i in range(c):
        log_w[i] = math.log(w[i] * inv_ref[i])
    ss = 0.0
    for k in range(b):
        acc = 0.0
        for i in range(c):
            acc += log_w[i] * m[i, k]
        r = acc - free[k]
        out[j + k] = r
        ss += r * r
    norm = math.sqrt(ss) + 1.0
    for k in range(b):
        out[j + b + k] = out[j + k] / norm
    out[j + 2 * b] = norm
