"""The motor state a model with actuation inputs needs, per sample, as align merges it.

A model trained with ``align.features.actuation`` on reads, after its FBG
features, the latest motor state at or before each sample within
``actuation_tolerance_s`` (``dataset.actuation.merge_actuation``, a backward
``merge_asof``): :class:`MotorInput` keeps the latest state pushed to it and
fills those columns for one sample the same way (``cable_residual`` from the
sample's own bending and the map stored in the model's spec). A sample
without such a state is not scored (``Detector.step`` returns NaN and the
state holds; the replay leaves it out, so a long hole sounds as the sensor
lost), as align drops it from the dataset.

Only recordings carry the motor state today (``contactguard sonify`` and
``demo`` replay their motor topic beside the FBG samples); the live sources'
packets carry FBG channels only, so ``contactguard run`` refuses such a model
(``online.inputs``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from contactguard.dataset.actuation import CABLE_INPUTS, actuation_names, actuation_values, bending_names, bending_spec, cable_residuals, merged_names
from contactguard.dataset.config import FeatureSpec
from contactguard.errors import ModelError


class MotorInput:
    """The actuation columns of ``spec`` for one sample at a time.

    ``motor_names``: the recording's motors, in recorded order;
    ``expected``: the model's actuation feature columns (its
    ``feature_columns`` after the FBG features), which the recording's motors
    must give; ``where`` names the model and the recording in a refusal."""

    def __init__(self, spec: FeatureSpec, motor_names: Sequence[str], channel_names: Sequence[str], expected: Sequence[str], where: str) -> None:
        from contactguard.dataset.features import make_row_transform

        names = actuation_names(spec, motor_names, channel_names)
        if names != list(expected):
            raise ModelError(
                f"{where}: the model's actuation inputs are {list(expected)} but the recording's motors {list(motor_names)} give {names}; "
                "replay a recording of the rig the model was trained on"
            )
        self.spec = spec
        self.motor_names = list(motor_names)
        self.columns = merged_names(spec, motor_names)
        self._tol_ns = int(round(spec.actuation_tolerance_s * 1e9))
        self._t: int | None = None
        self._v = np.full(len(self.columns), np.nan)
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
            self._bend = np.zeros(len(bending_names(channel_names)))
            self._bend_of = make_row_transform(bending_spec(spec), channel_names, self._bend)

    def track(self, motors: pd.DataFrame, source: str) -> tuple[np.ndarray, np.ndarray]:
        """A recording's motor table as ``(t_ns, states)``, in time order, each
        state in :attr:`columns` order (what :meth:`push` takes)."""
        if motors is None or motors.empty:
            raise ModelError(f"{source} has no motor state (/cm/motors/state) but the model needs actuation inputs; replay a recording with its motors")
        values = actuation_values(motors, self.spec, self.motor_names, source).sort_values("t_ns", kind="stable")
        return values["t_ns"].to_numpy(np.int64), values[self.columns].to_numpy(np.float64)

    def push(self, t_ns: int, state: np.ndarray) -> None:
        """The motor state at device time ``t_ns`` (the latest one wins)."""
        self._t = int(t_ns)
        self._v[:] = state

    def reset(self) -> None:
        self._t = None

    def fill(self, wavelength_nm: np.ndarray, t_ns: int, out: np.ndarray) -> bool:
        """The actuation columns of the sample at ``t_ns`` into ``out``; False
        (``out`` untouched) when no state at or before it is within the
        tolerance, or the latest lacks a chosen signal."""
        if self._t is None or t_ns < self._t or t_ns - self._t > self._tol_ns or not np.isfinite(self._v).all():
            return False
        j = k = 0
        for kind, width, used in self._layout:
            if kind == "copy":
                out[j : j + width] = self._v[k : k + width]
            else:
                self._bend_of(wavelength_nm)
                out[j : j + width] = cable_residuals(self._bend[None, :], self._v[None, k : k + used], self._cable)[0]
            j += width
            k += used
        return True
