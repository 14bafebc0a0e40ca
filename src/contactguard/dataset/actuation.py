"""Actuation inputs: the motor state merged onto each FBG sample (optional).

With ``align.features.actuation`` on, every labelled FBG sample gets the
latest motor state at or before its ``t_ns`` (``pandas.merge_asof``,
backward: a feature must not look ahead, and the online runner could only
have the last state it received), within ``actuation_tolerance_s``. A sample
without a motor state that close is dropped and counted; a session with no
motor state at all is refused. The columns are named by
:func:`actuation_names`, in ``actuation_signals`` order.

Motor and FBG clocks: the recordings stamp both with the host's device time
(docs/architecture.md), so no offset is estimated here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from contactguard.dataset.config import FeatureSpec
from contactguard.errors import DatasetError


def motor_names_of(motors: pd.DataFrame) -> list[str]:
    """Motor names in recorded order, from the ``position_<m>_m`` columns of motors.parquet."""
    return [c[len("position_") : -len("_m")] for c in motors.columns if c.startswith("position_") and c.endswith("_m")]


def actuation_names(spec: FeatureSpec, motor_names: Sequence[str]) -> list[str]:
    """The actuation feature columns of ``spec`` (empty when it is off)."""
    if not spec.actuation:
        return []
    names: list[str] = []
    for signal in spec.actuation_signals:
        if signal == "position":
            names += [f"position_{m}_m" for m in motor_names]
        elif signal == "tension":
            names += [f"tension_{m}_n" for m in motor_names]
        elif signal == "bend":
            names.append("bend_cmd_rad")
        else:
            names += ["tension_diff_n", "tension_sum_n"]
    return names


def actuation_values(motors: pd.DataFrame, spec: FeatureSpec, motor_names: Sequence[str], source: str) -> pd.DataFrame:
    """``t_ns`` and the actuation columns of ``spec``, one row per motor state."""
    derived = {"bend", "tension_balance"} & set(spec.actuation_signals)
    if derived and len(motor_names) < 2:
        raise DatasetError(
            f"{source}: align.features.actuation_signals {sorted(derived)} need an antagonistic pair of motors, "
            f"the recording has {list(motor_names)}; use position and tension only"
        )
    out = pd.DataFrame({"t_ns": motors["t_ns"].to_numpy(np.int64)})
    for signal in spec.actuation_signals:
        if signal in ("position", "tension"):
            unit = "m" if signal == "position" else "n"
            for m in motor_names:
                out[f"{signal}_{m}_{unit}"] = motors[f"{signal}_{m}_{unit}"].to_numpy(np.float64)
        elif signal == "bend":
            u1, u2 = (motors[f"position_{m}_m"].to_numpy(np.float64) for m in motor_names[:2])
            # each cable's stroke is r * bend about its pretension stroke (rig.mechanics.Rod.strokes_m)
            out["bend_cmd_rad"] = (u1 - u2) / (2e-3 * spec.actuation_lever_arm_mm)
        else:
            t1, t2 = (motors[f"tension_{m}_n"].to_numpy(np.float64) for m in motor_names[:2])
            out["tension_diff_n"] = t1 - t2
            out["tension_sum_n"] = t1 + t2
    return out


def merge_actuation(
    t_ns: np.ndarray, motors: pd.DataFrame | None, spec: FeatureSpec, motor_names: Sequence[str], session_id: str
) -> tuple[pd.DataFrame, np.ndarray]:
    """The actuation columns at each sample time and which samples have them.

    ``t_ns``: the samples' times (any order); ``motors``: this session's rows of
    motors.parquet. Returns the columns for the kept samples (in ``t_ns`` order
    of the input, kept rows only) and the boolean mask of kept samples.
    """
    if motors is None or motors.empty:
        raise DatasetError(
            f"align: session {session_id} has no motor state (/cm/motors/state, data/interim/motors.parquet) but align.features.actuation is on; "
            "record the motors or set align.features.actuation=false"
        )
    values = actuation_values(motors, spec, motor_names, f"session {session_id}").sort_values("t_ns", kind="stable")
    left = pd.DataFrame({"t_ns": np.asarray(t_ns, dtype=np.int64), "_row": np.arange(len(t_ns))}).sort_values("t_ns", kind="stable")
    merged = pd.merge_asof(
        left, values.rename(columns={"t_ns": "t_motor_ns"}), left_on="t_ns", right_on="t_motor_ns",
        direction="backward", tolerance=int(round(spec.actuation_tolerance_s * 1e9)),
    ).sort_values("_row", kind="stable")
    names = actuation_names(spec, motor_names)
    # a motor state whose chosen signals are all present; a lost reading counts as none
    has = merged["t_motor_ns"].notna().to_numpy() & merged[names].notna().all(axis=1).to_numpy()
    return merged.loc[has, names].reset_index(drop=True), has
