"""Every FBG sample gets the camera label valid at its time.

Per session: estimate the camera clock (``dataset.offset``), put the labels
on the FBG clock, ``pandas.merge_asof`` them onto the samples within the
tolerance, drop and count samples left without one, compute the features.
Features other than raw use a per-channel reference wavelength: given in
config, or fitted here from the offline sessions' first seconds (never the
unseen ones), and stored with the spec in dataset.json.
The simulator's ground truth rides along as ``gt_contact``, ``gt_s_mm`` (the
contact's arc length from the base) and ``gt_force_n`` (never features), and
its camera clock only measures the estimate. The vision label's contact
location rides along the collision label as ``label_s_mm`` (NaN without a
contact); ``gt_force_n`` is the force label where the recording has a force
topic (``source.topics.force``), NaN without one. With
``align.features.actuation`` on, the motor state joins each sample
(``dataset.actuation``), after the FBG features; ``cable_residual`` among
its signals, the map from the motor state to the free bending is fitted here
on the offline free-sweep sessions and stored with the spec, like the reference.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from contactguard.dataset.actuation import (
    CABLE_INPUTS,
    CABLE_TERMS,
    actuation_names,
    bending_names,
    bending_spec,
    cable_design,
    cable_residual_names,
    cable_residuals,
    fit_cable_model,
    merge_actuation,
    motor_names_of,
)
from contactguard.dataset.config import AlignConfig, FeatureSpec
from contactguard.dataset.features import compute_stream, feature_names, make_transform
from contactguard.dataset.offset import ClockEstimate, estimate_clock, fbg_bending_signal, image_signal
from contactguard.errors import DatasetError
from contactguard.recordings.sessions_table import camera_clock

ID_COLUMNS = ("session_id", "placement_id", "material", "role", "t_ns")
LABEL_NEEDED = ("session_id", "frame_index", "t_ns", "collision", "valid", "cm_cx_px", "cm_cy_px")
SESSION_NEEDED = ("session_id", "role", "material", "placement_id", "channel_names")


@dataclass
class SessionAlignment:
    table: pd.DataFrame
    report: dict[str, Any] = field(default_factory=dict)
    # the labelled samples' wavelengths (n, C), in the table's row order
    wavelength_nm: np.ndarray | None = None
    # every FBG sample of the session, in time order (the temporal features'
    # references can be unlabelled samples), and where the table's rows are in it
    session_t_ns: np.ndarray | None = None
    session_wavelength_nm: np.ndarray | None = None
    rows: np.ndarray | None = None


def require_columns(df: pd.DataFrame, needed: tuple[str, ...], source: str) -> None:
    missing = [c for c in needed if c not in df.columns]
    if missing:
        raise DatasetError(f"{source}: lacks column(s) {', '.join(missing)}; see docs/architecture.md and re-run the stage that writes it")


def channel_layout(sessions: pd.DataFrame, source: str = "sessions") -> list[str]:
    """The one channel layout all sessions share (ingest guarantees it; checked again)."""
    layouts = {}
    for sid, text in zip(sessions["session_id"], sessions["channel_names"]):
        try:
            names = json.loads(text) if isinstance(text, str) else list(text)
        except json.JSONDecodeError:
            raise DatasetError(f"{source}: session {sid}: channel_names is not JSON text") from None
        layouts[str(sid)] = [str(n) for n in names]
    distinct = {tuple(v) for v in layouts.values()}
    if len(distinct) != 1:
        first = next(iter(layouts))
        other = next(s for s, v in layouts.items() if v != layouts[first])
        raise DatasetError(f"{source}: session {other} has channels {layouts[other]}, session {first} has {layouts[first]}; all sessions must share one layout")
    return list(distinct.pop())


def align_session(
    session: pd.Series,
    fbg: pd.DataFrame,
    labels: pd.DataFrame,
    ground_truth: pd.DataFrame | None,
    channel_names: list[str],
    cfg: AlignConfig,
    *,
    features: FeatureSpec | None = None,
    with_force: bool = True,
) -> SessionAlignment:
    """One session's labelled samples (columns of the dataset tables) and its report block.

    ``with_force``: the recording's force topic labels ``gt_force_n`` (else NaN).

    Features from ``features`` (default ``cfg.features``); ``build_dataset``
    passes none and adds them with :func:`add_features` once the reference is fitted.
    """
    sid = str(session["session_id"])
    fbg = fbg.sort_values("t_ns", kind="stable")
    w = fbg[channel_names].to_numpy(np.float64)
    t_fbg = fbg["t_ns"].to_numpy(np.int64)
    valid = labels[labels["valid"].astype(bool)].sort_values("t_ns", kind="stable")

    clock = _estimate(valid, t_fbg, w, channel_names, cfg)
    right = pd.DataFrame(
        {
            "t_label_ns": clock.corrected(valid["t_ns"].to_numpy(np.int64)),
            "label": valid["collision"].to_numpy(np.int8),
            "label_s_mm": valid["contact_s_mm"].to_numpy(np.float64) if "contact_s_mm" in valid.columns else np.nan,
        }
    ).sort_values("t_label_ns", kind="stable")
    left = pd.DataFrame({"t_ns": t_fbg, "_row": np.arange(len(t_fbg))})
    merged = pd.merge_asof(
        left, right, left_on="t_ns", right_on="t_label_ns", direction=cfg.direction,
        tolerance=int(round(cfg.tolerance_s * 1e9)),
    )
    has = merged["label"].notna().to_numpy()
    rows = merged["_row"].to_numpy()[has]

    table = pd.DataFrame(
        {
            "session_id": sid,
            "placement_id": str(session["placement_id"]),
            "material": str(session["material"]),
            "role": str(session["role"]),
            "t_ns": t_fbg[rows],
        }
    )
    table["label"] = merged["label"].to_numpy()[has].astype(np.int8)
    table["gt_contact"] = _gt_at(ground_truth, t_fbg[rows])
    label_s = merged["label_s_mm"].to_numpy(np.float64)[has]
    table["label_s_mm"] = np.where(table["label"].to_numpy() > 0, label_s, np.nan)
    table["gt_s_mm"] = _gt_value_at(ground_truth, t_fbg[rows], "contact_s_m", 1e3)
    table["gt_force_n"] = _gt_value_at(ground_truth, t_fbg[rows], "force_n", 1.0) if with_force else np.nan

    report: dict[str, Any] = {
        "role": str(session["role"]),
        "material": str(session["material"]),
        "fbg_samples": int(len(t_fbg)),
        "labelled_samples": int(rows.size),
        "dropped_samples": int(len(t_fbg) - rows.size),
        "labelled_fraction": rows.size / len(t_fbg) if len(t_fbg) else 0.0,
        "samples_with_lost_peak": int((~np.isfinite(w[rows])).any(axis=1).sum()) if rows.size else 0,
        "valid_frames": int(len(valid)),
        "offset_estimate_ns": clock.offset_ns,
        "drift_estimate_ppm": clock.drift_ppm,
        "offset_method": clock.method,
        "offset_correlation": clock.correlation,
        "drift_windows_used": clock.windows_used,
    }
    truth = camera_clock(session.get("meta_json"))  # the simulator's, for measurement only
    if truth is not None:
        report["offset_true_ns"] = truth["offset_ns"]
        report["drift_true_ppm"] = truth["drift_ppm"]
        report["offset_error_ns"] = clock.offset_ns - truth["offset_ns"]
    gt = table["gt_contact"].to_numpy()
    if (gt >= 0).any():
        # measurement only: the aligned labels against the simulator's truth
        report["label_agreement_with_ground_truth"] = float(np.mean(table["label"].to_numpy()[gt >= 0] == gt[gt >= 0]))
    result = SessionAlignment(table, report, w[rows], t_fbg, w, rows)
    return add_features(result, features or cfg.features, channel_names)


def add_features(result: SessionAlignment, spec: FeatureSpec, channel_names: list[str]) -> SessionAlignment:
    """The session's table with the feature columns of ``spec`` (after the id columns).

    Temporal features are computed over every FBG sample of the session, as the
    runner sees them, and then taken at the labelled rows.
    """
    names = feature_names(spec, channel_names)
    if spec.temporal.enabled:
        if result.session_t_ns is None or result.session_wavelength_nm is None or result.rows is None:
            raise DatasetError("align: temporal features need the session's every sample (SessionAlignment.session_t_ns); use align_session")
        feats = compute_stream(result.session_t_ns, result.session_wavelength_nm, spec, channel_names)[result.rows]
    else:
        w = result.wavelength_nm if result.wavelength_nm is not None else np.empty((0, len(channel_names)))
        feats = make_transform(spec, channel_names)(w) if len(w) else np.empty((0, len(names)))
    table = result.table.drop(columns=[c for c in result.table.columns if c in names])
    at = len(ID_COLUMNS)
    block = pd.DataFrame(feats, columns=names, index=table.index)
    table = pd.concat([table.iloc[:, :at], block, table.iloc[:, at:]], axis=1)
    return SessionAlignment(table, result.report, result.wavelength_nm, result.session_t_ns, result.session_wavelength_nm, result.rows)


def add_actuation(result: SessionAlignment, motors: pd.DataFrame | None, spec: FeatureSpec, motor_names: list[str], session_id: str) -> SessionAlignment:
    """The session's samples that have a motor state within ``spec.actuation_tolerance_s``,
    with its actuation columns after the id columns; the others are dropped and
    counted in the report (``actuation_dropped_samples``). With the inputs for
    the regressors only (``spec.regressor_actuation``), every sample stays (the
    detector reads FBG only): those without a motor state get NaN there,
    counted as ``actuation_missing_samples``."""
    block, has = merge_actuation(result.table["t_ns"].to_numpy(np.int64), motors, spec, motor_names, session_id)
    if spec.regressor_actuation:
        full = pd.DataFrame(np.nan, index=result.table.index, columns=block.columns)
        full.loc[has] = block.to_numpy()
        table = pd.concat([result.table.iloc[:, : len(ID_COLUMNS)], full, result.table.iloc[:, len(ID_COLUMNS) :]], axis=1)
        report = {**result.report, "actuation_missing_samples": int((~has).sum())}
        return SessionAlignment(table, report, result.wavelength_nm, result.session_t_ns, result.session_wavelength_nm, result.rows)
    table = result.table[has].reset_index(drop=True)
    at = len(ID_COLUMNS)
    table = pd.concat([table.iloc[:, :at], block, table.iloc[:, at:]], axis=1)
    dropped = int((~has).sum())
    report = dict(result.report)
    report["actuation_dropped_samples"] = dropped
    report["labelled_samples"] = report["labelled_samples"] - dropped
    report["dropped_samples"] = report["dropped_samples"] + dropped
    report["labelled_fraction"] = report["labelled_samples"] / report["fbg_samples"] if report["fbg_samples"] else 0.0
    w = result.wavelength_nm[has] if result.wavelength_nm is not None else None
    # the session's every sample stays (the temporal features' references may be dropped rows)
    rows = result.rows[has] if result.rows is not None else None
    return SessionAlignment(table, report, w, result.session_t_ns, result.session_wavelength_nm, rows)


def fit_reference(
    offline: dict[str, tuple[SessionAlignment, np.ndarray]], channel_names: list[str], window_s: float
) -> tuple[tuple[float, ...], dict[str, Any]]:
    """Per-channel unstrained wavelength: the median over each offline session's
    first ``window_s`` seconds (from its first FBG sample), averaged over the sessions.

    ``offline`` maps session id to its alignment and all its FBG ``t_ns``. The
    window must be labelled and free of collision (the CM starts straight and
    free): a session where it is not is refused, by name.
    """
    if not offline:
        raise DatasetError("align: no offline session with FBG samples to fit features.reference_wavelength_nm from; give it in align.features")
    medians = []
    per_session: dict[str, Any] = {}
    for sid, (result, t_all) in offline.items():
        t0 = int(t_all.min())
        end = t0 + int(round(window_s * 1e9))
        n_window = int(np.count_nonzero(t_all < end))
        t = result.table["t_ns"].to_numpy(np.int64)
        inside = t < end
        if n_window == 0 or inside.sum() < 0.5 * n_window:
            raise DatasetError(
                f"align: session {sid}: only {int(inside.sum())} of its {n_window} FBG samples in the first {window_s} s have a camera label; "
                "the reference wavelength needs a labelled, collision-free start (give align.features.reference_wavelength_nm or change align.reference_window_s)"
            )
        labels = result.table["label"].to_numpy()[inside]
        if labels.any():
            first = (t[inside][labels > 0][0] - t0) / 1e9
            raise DatasetError(
                f"align: session {sid}: the camera sees a collision {first:.3f} s into the reference window of {window_s} s; "
                "the reference wavelength needs a collision-free start (shorten align.reference_window_s or give align.features.reference_wavelength_nm)"
            )
        assert result.wavelength_nm is not None
        w = result.wavelength_nm[inside]
        with np.errstate(all="ignore"):
            finite = np.isfinite(w).any(axis=0)
        if not finite.all():
            lost = [c for c, ok in zip(channel_names, finite) if not ok]
            raise DatasetError(f"align: session {sid}: channel(s) {', '.join(lost)} lost their peak for the whole reference window of {window_s} s")
        med = np.nanmedian(w, axis=0)
        medians.append(med)
        per_session[sid] = int(inside.sum())
    stack = np.vstack(medians)
    ref = stack.mean(axis=0)
    info = {
        "source": "fitted",
        "window_s": window_s,
        "sessions": per_session,  # session -> samples used
        "wavelength_nm": dict(zip(channel_names, (float(v) for v in ref))),
        # across the sessions: how much the start moved (temperature shows here as a common shift)
        "spread_ppm": dict(zip(channel_names, (float(v) for v in 1e6 * (stack.max(axis=0) - stack.min(axis=0)) / ref))),
    }
    return tuple(float(v) for v in ref), info


def _estimate(valid: pd.DataFrame, t_fbg: np.ndarray, w: np.ndarray, channel_names: list[str], cfg: AlignConfig) -> ClockEstimate:
    # clear frames only: in a collision part of the CM may hide in the obstacle
    valid = valid[valid["collision"] == 0]
    keep_c, cam = image_signal(valid["cm_cx_px"].to_numpy(np.float64), valid["cm_cy_px"].to_numpy(np.float64))
    keep_f, fbg = fbg_bending_signal(w, channel_names)
    return estimate_clock(valid["t_ns"].to_numpy(np.int64)[keep_c], cam, t_fbg[keep_f], fbg, cfg.offset)


def _gt_at(ground_truth: pd.DataFrame | None, t_ns: np.ndarray) -> np.ndarray:
    """Ground-truth contact at each sample time (one GT row per FBG sample); -1 where none."""
    if ground_truth is None or ground_truth.empty or t_ns.size == 0:
        return np.full(t_ns.size, -1, np.int8)
    gt = ground_truth.sort_values("t_ns")
    g_t = gt["t_ns"].to_numpy(np.int64)
    g_c = gt["contact"].to_numpy().astype(np.int8)
    j = np.clip(np.searchsorted(g_t, t_ns), 0, g_t.size - 1)
    exact = g_t[j] == t_ns
    return np.where(exact, g_c[j], -1).astype(np.int8)


def _gt_value_at(ground_truth: pd.DataFrame | None, t_ns: np.ndarray, column: str, scale: float) -> np.ndarray:
    """A ground-truth column (times ``scale``) at each sample time; NaN where none was recorded."""
    if ground_truth is None or ground_truth.empty or column not in ground_truth.columns or t_ns.size == 0:
        return np.full(t_ns.size, np.nan)
    gt = ground_truth.sort_values("t_ns")
    g_t = gt["t_ns"].to_numpy(np.int64)
    g_v = gt[column].to_numpy(np.float64) * scale
    j = np.clip(np.searchsorted(g_t, t_ns), 0, g_t.size - 1)
    return np.where(g_t[j] == t_ns, g_v[j], np.nan)


TARGET_COLUMNS = ("label_s_mm", "gt_s_mm", "gt_force_n")


def build_dataset(
    sessions: pd.DataFrame,
    fbg: pd.DataFrame,
    labels: pd.DataFrame,
    ground_truth: pd.DataFrame | None,
    cfg: AlignConfig,
    *,
    motors: pd.DataFrame | None = None,
    progress: bool | None = None,
    with_force: bool = True,
) -> tuple[pd.DataFrame, pd.DataFrame, dict[str, Any], dict[str, Any]]:
    """``(offline, unseen, dataset_json, report)`` from the ingest tables and the labels.

    ``motors`` (motors.parquet) is read only with ``cfg.features.actuation`` on;
    ``with_force`` false (no force topic): ``gt_force_n`` is NaN throughout.
    """
    import sys

    from rich.progress import track

    require_columns(sessions, SESSION_NEEDED, "sessions.parquet")
    require_columns(labels, LABEL_NEEDED, "labels.parquet")
    channel_names = channel_layout(sessions, "sessions.parquet")
    require_columns(fbg, ("session_id", "t_ns", *channel_names), "fbg.parquet")
    fbg_by = dict(tuple(fbg.groupby("session_id", sort=False)))
    lab_by = dict(tuple(labels.groupby("session_id", sort=False)))
    gt_by = dict(tuple(ground_truth.groupby("session_id", sort=False))) if ground_truth is not None and len(ground_truth) else {}
    empty_labels = labels.iloc[0:0]
    # inputs for the regressors only, where the recordings cannot give them: the
    # regressors read the FBG features alone, as without a force topic there is no
    # force model (the detector never read them); reports/align.json says why
    without = regressor_inputs_missing(sessions, motors, cfg.features)
    if without:
        cfg = cfg.model_copy(update={"features": cfg.features.model_copy(update={"actuation": False})})
    actuation = cfg.features.actuation
    motor_names = motor_names_of(motors) if actuation and motors is not None else []
    motors_by = dict(tuple(motors.groupby("session_id", sort=False))) if actuation and motors is not None and len(motors) else {}
    show = sys.stderr.isatty() if progress is None else progress
    results: dict[str, tuple[SessionAlignment, np.ndarray, str]] = {}
    per_session: dict[str, Any] = {}
    for _, session in track(list(sessions.iterrows()), description="aligning sessions", disable=not show):
        sid = str(session["session_id"])
        if session["role"] not in ("offline", "unseen"):
            raise DatasetError(f"sessions.parquet: session {sid} has role {session['role']!r}; expected offline or unseen")
        s_fbg = fbg_by.get(sid)
        if s_fbg is None or s_fbg.empty:
            per_session[sid] = {"role": str(session["role"]), "fbg_samples": 0, "labelled_samples": 0, "dropped_samples": 0, "labelled_fraction": 0.0}
            continue
        result = align_session(session, s_fbg, lab_by.get(sid, empty_labels), gt_by.get(sid), channel_names, cfg, features=FeatureSpec(), with_force=with_force)
        if actuation:
            result = add_actuation(result, motors_by.get(sid), cfg.features, motor_names, sid)
        results[sid] = (result, s_fbg["t_ns"].to_numpy(np.int64), str(session["role"]))
        per_session[sid] = result.report
    spec, reference = _fitted_spec(cfg, results, channel_names)
    cable: dict[str, Any] = {}
    if spec.cable_residual:
        spec, cable = _fit_cable_model(spec, results, channel_names)
    names = feature_names(spec, channel_names) + actuation_names(spec, motor_names, channel_names)
    # the inputs for the location and force regressors only: after the detector's, never the detector's
    n_detector = len(feature_names(spec, channel_names)) if spec.regressor_actuation else len(names)
    tables = [add_cable_residuals(add_features(r, spec, channel_names), spec, channel_names).table for r, _, _ in results.values()]
    columns = [*ID_COLUMNS, *names, "label", "gt_contact", *TARGET_COLUMNS]
    data = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame(columns=columns)
    data = data[columns]
    offline = data[data["role"] == "offline"].reset_index(drop=True)
    unseen = data[data["role"] == "unseen"].reset_index(drop=True)
    if offline.empty:
        raise DatasetError("align: no offline sample has a camera label; check the label stage's report and align.tolerance_s")
    meta = {
        "feature_columns": names[:n_detector],
        **({"regressor_columns": names[n_detector:]} if n_detector < len(names) else {}),
        "channel_names": channel_names,
        # cable_model only where fitted: a dataset without it reads as before
        "features": spec.dump(),
        "label": "label",
        "group": "placement_id",
        # regression targets (NaN where not labelled): the vision contact location,
        # the true one and the force (docs/labels.md)
        "location_label": "label_s_mm",
        "force_label": "gt_force_n" if with_force and bool(np.isfinite(offline["gt_force_n"]).any()) else None,
        "wavelength_range_nm": wavelength_range(fbg, sessions, channel_names),
    }
    summary = {**_summary(per_session), "reference_wavelength": reference}
    if without:
        summary["actuation"] = {"signals": [], "for": "regressors", "configured_signals": list(spec.actuation_signals), "not_used": without}
    if actuation:
        summary["actuation"] = {
            "signals": list(spec.actuation_signals),
            "for": spec.actuation_for,
            "motor_names": motor_names,
            "tolerance_s": spec.actuation_tolerance_s,
            "dropped_samples": sum(r.get("actuation_dropped_samples", 0) for r in per_session.values()),
            **({"missing_samples": sum(r.get("actuation_missing_samples", 0) for r in per_session.values())} if spec.regressor_actuation else {}),
            **({"cable_model": cable} if cable else {}),
        }
    return offline, unseen, meta, summary


def regressor_inputs_missing(sessions: pd.DataFrame, motors: pd.DataFrame | None, spec: FeatureSpec) -> str | None:
    """Why the regressors' own actuation inputs (``actuation_for: regressors``)
    cannot be made from these recordings, or None when they can (or are not asked for)."""
    if not spec.regressor_actuation:
        return None
    if motors is None or motors.empty:
        return "the recordings carry no motor state (source.topics.motors); location and force read the FBG features alone"
    offline = sessions.loc[sessions["role"] == "offline", "placement_id"].astype(str)
    if spec.cable_residual and not offline.str.startswith("free").any():
        return (
            "cable_residual's map is fitted on offline free-sweep sessions (placement_id free<i>) and there is none; "
            "location and force read the FBG features alone (record a minute of free sweeps with the obstacle removed)"
        )
    return None


def wavelength_range(fbg: pd.DataFrame, sessions: pd.DataFrame, channel_names: list[str]) -> dict[str, list[float]]:
    """Per channel, the smallest and largest raw wavelength (nm) of the offline
    sessions' samples, as ingest stored them (lost peaks ignored): the range the
    model is trained on, which the online runner's plausibility check widens by
    ``runner.plausibility.margin_nm`` (docs/online.md)."""
    offline = sessions.loc[sessions["role"] == "offline", "session_id"]
    seen = fbg.loc[fbg["session_id"].isin(offline), channel_names].agg(["min", "max"])
    return {"min": seen.loc["min"].astype(float).tolist(), "max": seen.loc["max"].astype(float).tolist()}


def _fitted_spec(
    cfg: AlignConfig, results: dict[str, tuple[SessionAlignment, np.ndarray, str]], channel_names: list[str]
) -> tuple[FeatureSpec, dict[str, Any]]:
    """The feature spec with its reference wavelength, and the report's block on it."""
    spec = cfg.features
    if not (spec.uses_log or spec.cable_residual):
        return spec, {"source": "none"}
    if spec.reference_wavelength_nm is not None:
        return spec, {"source": "config", "wavelength_nm": dict(zip(channel_names, spec.reference_wavelength_nm))}
    offline = {sid: (r, t) for sid, (r, t, role) in results.items() if role == "offline"}
    ref, info = fit_reference(offline, channel_names, cfg.reference_window_s)
    return spec.model_copy(update={"reference_wavelength_nm": ref}), info


def _bending(result: SessionAlignment, spec: FeatureSpec, channel_names: list[str]) -> np.ndarray:
    """The labelled samples' bending vectors (n, 2 x nodes), ppm, against the spec's reference."""
    w = result.wavelength_nm if result.wavelength_nm is not None else np.empty((0, len(channel_names)))
    return make_transform(bending_spec(spec), channel_names)(w) if len(w) else np.empty((0, len(bending_names(channel_names))))


def _fit_cable_model(
    spec: FeatureSpec, results: dict[str, tuple[SessionAlignment, np.ndarray, str]], channel_names: list[str]
) -> tuple[FeatureSpec, dict[str, Any]]:
    """The spec with ``cable_model`` fitted on the offline free-sweep sessions, and the report's block on it."""
    bend, inputs, sessions = [], [], []
    for sid, (r, _, role) in results.items():
        if role == "offline" and len(r.table) and str(r.table["placement_id"].iloc[0]).startswith("free"):
            bend.append(_bending(r, spec, channel_names))
            inputs.append(r.table[list(CABLE_INPUTS)].to_numpy(np.float64))
            sessions.append(sid)
    if not sessions:
        raise DatasetError(
            "align: align.features.actuation_signals has cable_residual, whose map is fitted on offline free-sweep sessions "
            "(placement_id free<i>), and there is none; record a minute of free sweeps with the obstacle removed "
            "(sim.offline_free_sessions) or drop cable_residual"
        )
    b, x = np.concatenate(bend), np.concatenate(inputs)
    ok = np.isfinite(b).all(axis=1) & np.isfinite(x).all(axis=1)
    coef = fit_cable_model(b[ok], x[ok], spec.cable_map)
    fit = b[ok] - cable_design(x[ok], spec.cable_map) @ coef
    names = bending_names(channel_names)
    info = {
        "sessions": sessions,
        "samples": int(ok.sum()),
        "map": spec.cable_map,
        "inputs": list(CABLE_TERMS[spec.cable_map]),
        "bending_rms_ppm": dict(zip(names, np.sqrt((b[ok] ** 2).mean(axis=0)).round(1).tolist(), strict=True)),
        "residual_rms_ppm": dict(zip(names, np.sqrt((fit**2).mean(axis=0)).round(1).tolist(), strict=True)),
    }
    return spec.model_copy(update={"cable_model": tuple(tuple(float(v) for v in row) for row in coef)}), info


def add_cable_residuals(result: SessionAlignment, spec: FeatureSpec, channel_names: list[str]) -> SessionAlignment:
    """With ``cable_residual`` on, the merged cable inputs replaced by the residual columns (in place)."""
    if not spec.cable_residual:
        return result
    if spec.cable_model is None:
        raise DatasetError("align: cable_residual needs the spec's cable_model, which align fits on the offline free sweeps; it is never given by hand")
    table = result.table
    values = cable_residuals(_bending(result, spec, channel_names), table[list(CABLE_INPUTS)].to_numpy(np.float64), np.asarray(spec.cable_model), spec.cable_map)
    at = table.columns.get_loc(CABLE_INPUTS[0])
    block = pd.DataFrame(values, columns=cable_residual_names(channel_names), index=table.index)
    table = table.drop(columns=list(CABLE_INPUTS))
    table = pd.concat([table.iloc[:, :at], block, table.iloc[:, at:]], axis=1)
    return SessionAlignment(table, result.report, result.wavelength_nm, result.session_t_ns, result.session_wavelength_nm, result.rows)


def _summary(per_session: dict[str, Any]) -> dict[str, Any]:
    n = sum(r.get("fbg_samples", 0) for r in per_session.values())
    kept = sum(r.get("labelled_samples", 0) for r in per_session.values())
    errs = [abs(r["offset_error_ns"]) for r in per_session.values() if "offset_error_ns" in r]
    est = [r["offset_estimate_ns"] for r in per_session.values() if "offset_estimate_ns" in r]
    by_role: dict[str, dict[str, int]] = {}
    for r in per_session.values():
        role = by_role.setdefault(r.get("role", "?"), {"fbg_samples": 0, "labelled_samples": 0})
        role["fbg_samples"] += r.get("fbg_samples", 0)
        role["labelled_samples"] += r.get("labelled_samples", 0)
    return {
        "fbg_samples": n,
        "labelled_samples": kept,
        "dropped_samples": n - kept,
        "labelled_fraction": kept / n if n else 0.0,
        "labelled_fraction_by_role": {k: (v["labelled_samples"] / v["fbg_samples"] if v["fbg_samples"] else 0.0) for k, v in sorted(by_role.items())},
        "offset_estimate_ns": {
            "median": float(np.median(est)) if est else None,
            "min": int(min(est)) if est else None,
            "max": int(max(est)) if est else None,
        },
        "offset_abs_error_ns": {
            "median": float(np.median(errs)) if errs else None,
            "max": float(max(errs)) if errs else None,
            "sessions": len(errs),
        },
        "offset_methods": sorted({r.get("offset_method", "none") for r in per_session.values()}),
        "per_session": per_session,
    }
