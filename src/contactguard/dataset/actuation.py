"""Actuation inputs: the motor state merged onto each FBG sample (optional).

With ``align.features.actuation`` on, every labelled FBG sample gets the
latest motor state at or before its ``t_ns`` (``pandas.merge_asof``,
backward: a feature must not look ahead, and the online runner could only
have the last state it received), within ``actuation_tolerance_s``. A sample
without a motor state that close is dropped and counted; a session with no
motor state at all is refused. The columns are named by
:func:`actuation_names`, in ``actuation_signals`` order.

``cable_residual`` is the one input that mixes both sensors: per node, the
measured bending vector less what the cables alone bend it by. In free motion
the bending of every node is, to within about 1 %, a linear function of the
two cables' tensions and strokes, and closer with the cube of the tension
difference (``cable_map: tension_cubic``: 8 ppm left in a held-out free
sweep against 13-22; docs/labels.md); align fits that map by least squares on the
offline free-sweep sessions (placement ``free<i>``: obstacle removed, as a lab
records in a minute), stores it in the feature spec (``cable_model``) and
takes the residual of every sample: the bending a contact adds, free of the
trade-off between contact location and cable moment that curvature alone
cannot resolve (docs/labels.md). The residuals come with their profile (each
divided by their norm + 1 ppm) and the norm, like the shape features.

Motor and FBG clocks: the recordings stamp both with the host's device time
(docs/architecture.md), so no offset is estimated here.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from contactguard.dataset.config import CABLE_TERMS, FeatureSpec, TemporalSpec
from contactguard.errors import DatasetError


def motor_names_of(motors: pd.DataFrame) -> list[str]:
    """Motor names in recorded order, from the ``position_<m>_m`` columns of motors.parquet."""
    return [c[len("position_") : -len("_m")] for c in motors.columns if c.startswith("position_") and c.endswith("_m")]


# what "cable_residual" merges onto each sample before align has fitted its map
CABLE_INPUTS = ("cable_tension_diff_n", "cable_tension_sum_n", "cable_stroke_diff_m")


def bending_spec(spec: FeatureSpec) -> FeatureSpec:
    """``spec`` (its reference wavelength and fibre angles) computing the bending vectors alone: what the cable map predicts."""
    return spec.model_copy(update={"raw": False, "differential": False, "bending": True, "shape": False, "temporal": TemporalSpec(), "actuation": False})


def bending_maps(spec: FeatureSpec, channel_names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """``(m, inv_ref)``: a sample's bending vectors, the :func:`bending_names`
    components, are ``ln(wavelength_nm * inv_ref) @ m`` ((C, B), ppm), the maps
    of :func:`bending_spec`'s transform (the online cable residuals' one call)."""
    from contactguard.dataset.features import _INV_REF_NM, _log_maps

    m, _, at = _log_maps(bending_spec(spec), channel_names)
    assert m is not None and at is not None  # a bending spec always has them
    ref = spec.reference_wavelength_nm
    inv_ref = np.full(len(channel_names), _INV_REF_NM) if ref is None else 1.0 / np.asarray(ref, dtype=np.float64)
    return np.ascontiguousarray(m[:, at]), inv_ref


def bending_names(channel_names: Sequence[str]) -> list[str]:
    """The bending components the cable map predicts, ``n<k>_bend_{x,y}_ppm`` per node."""
    from contactguard.dataset.features import sample_feature_names

    return sample_feature_names(FeatureSpec(raw=False, bending=True), channel_names)


def cable_residual_names(channel_names: Sequence[str]) -> list[str]:
    """The ``cable_residual`` columns: per node the residual bending vector (ppm), its profile, and the norm."""
    bend = bending_names(channel_names)
    residuals = [c.replace("_bend_", "_cable_res_") for c in bend]
    return [*residuals, *(c.removesuffix("_ppm") for c in residuals), "cable_res_norm_ppm"]


def actuation_names(spec: FeatureSpec, motor_names: Sequence[str], channel_names: Sequence[str] = ()) -> list[str]:
    """The actuation feature columns of ``spec`` (empty when it is off);
    ``channel_names`` names the ``cable_residual`` columns."""
    return _names(spec, motor_names, lambda: cable_residual_names(channel_names))


def merged_names(spec: FeatureSpec, motor_names: Sequence[str]) -> list[str]:
    """The columns :func:`merge_actuation` returns: ``cable_residual`` as its inputs."""
    return _names(spec, motor_names, lambda: list(CABLE_INPUTS))


def _names(spec: FeatureSpec, motor_names: Sequence[str], cable) -> list[str]:  # noqa: ANN001 (a callable)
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
        elif signal == "cable_residual":
            names += cable()
        else:
            names += ["tension_diff_n", "tension_sum_n"]
    return names


def actuation_values(motors: pd.DataFrame, spec: FeatureSpec, motor_names: Sequence[str], source: str) -> pd.DataFrame:
    """``t_ns`` and the actuation columns of ``spec``, one row per motor state."""
    derived = {"bend", "tension_balance", "cable_residual"} & set(spec.actuation_signals)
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
        elif signal == "cable_residual":
            t1, t2 = (motors[f"tension_{m}_n"].to_numpy(np.float64) for m in motor_names[:2])
            u1, u2 = (motors[f"position_{m}_m"].to_numpy(np.float64) for m in motor_names[:2])
            out[CABLE_INPUTS[0]], out[CABLE_INPUTS[1]], out[CABLE_INPUTS[2]] = t1 - t2, t1 + t2, u1 - u2
        else:
            t1, t2 = (motors[f"tension_{m}_n"].to_numpy(np.float64) for m in motor_names[:2])
            out["tension_diff_n"] = t1 - t2
            out["tension_sum_n"] = t1 + t2
    return out


def state_columns(motor_names: Sequence[str]) -> list[str]:
    """One motor state as a row of numbers: every motor's position, then every
    motor's tension (``position_<m>_m``..., ``tension_<m>_n``...), the
    recording's motors table without ``t_ns``; what a live motor message carries."""
    from contactguard.recordings.session import motor_columns

    return motor_columns(list(motor_names))[1:]


def actuation_map(spec: FeatureSpec, motor_names: Sequence[str], source: str) -> np.ndarray:
    """The matrix ``A`` (len(merged_names), len(state_columns)) with
    ``merged = A @ state`` for one motor state in :func:`state_columns` order.

    Every merged column is linear in the state (a copy, a difference or sum of
    two motors, a stroke difference over the lever arm), so ``A`` is read off
    :func:`actuation_values` at the unit states: one definition of the inputs,
    for a table (align, a replay) and for one message at a time (the live runner).
    """
    columns = state_columns(motor_names)
    unit = pd.DataFrame(np.eye(len(columns)), columns=columns)
    unit.insert(0, "t_ns", np.zeros(len(columns), np.int64))
    return actuation_values(unit, spec, motor_names, source)[merged_names(spec, motor_names)].to_numpy(np.float64).T.copy()


def cable_design(inputs: np.ndarray, cable_map: str = "linear") -> np.ndarray:
    """The :data:`CABLE_TERMS` of ``cable_map`` per row, from the :data:`CABLE_INPUTS` columns (n, 3):
    ``[1, T_1 - T_2, T_1 + T_2, u_1 - u_2]``, then ``(T_1 - T_2)^3`` for ``tension_cubic``."""
    inputs = np.asarray(inputs, dtype=np.float64)
    columns = [np.ones(len(inputs)), inputs]
    if cable_map == "tension_cubic":
        columns.append(inputs[:, :1] ** 3)
    elif cable_map != "linear":
        raise DatasetError(f"unknown cable map {cable_map!r}; one of {', '.join(CABLE_TERMS)}")
    return np.column_stack(columns)


def fit_cable_model(bending_ppm: np.ndarray, inputs: np.ndarray, cable_map: str = "linear") -> np.ndarray:
    """The least-squares map (terms, B) from :func:`cable_design` to the bending components (n, B)."""
    coef, *_ = np.linalg.lstsq(cable_design(inputs, cable_map), np.asarray(bending_ppm, dtype=np.float64), rcond=None)
    return coef


def cable_residuals(bending_ppm: np.ndarray, inputs: np.ndarray, cable_model: np.ndarray, cable_map: str = "linear") -> np.ndarray:
    """The :func:`cable_residual_names` columns (n, 2B + 1): the residual
    bending, the residual profile (each over the norm + 1 ppm) and that norm."""
    residual = np.asarray(bending_ppm, dtype=np.float64) - cable_design(inputs, cable_map) @ np.asarray(cable_model, dtype=np.float64)
    norm = np.sqrt((residual**2).sum(axis=1, keepdims=True)) + 1.0  # ppm; +1 keeps a free sample finite
    return np.concatenate([residual, residual / norm, norm], axis=1)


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
    names = merged_names(spec, motor_names)
    # a motor state whose chosen signals are all present; a lost reading counts as none
    has = merged["t_motor_ns"].notna().to_numpy() & merged[names].notna().all(axis=1).to_numpy()
    return merged.loc[has, names].reset_index(drop=True), has
