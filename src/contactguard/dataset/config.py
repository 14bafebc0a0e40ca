"""Time alignment of FBG samples with camera labels, and the per-sample
features (config group ``align``)."""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import Field, model_validator

from contactguard.section import Section


class TemporalSpec(Section):
    """Causal temporal features (``dataset.temporal``): for each lag, the change
    of each base feature since the latest sample at least ``lag`` older, on
    device time ``t_ns``. Off (no lags) by default."""

    # each lag adds one delta per base feature: x(t) - x(ref), ref the latest
    # sample at or before t - lag in the same segment (its first sample when
    # none is that old); empty: no temporal features
    lags_ms: tuple[float, ...] = ()
    # the base features: "shape" (n<k>_shape_x/y and bend_norm_ppm; needs
    # shape: true) or "bending" (n<k>_bend_x/y_ppm; needs bending: true)
    of: Literal["shape", "bending"] = "shape"
    # a segment restarts after a longer gap between valid samples (a device
    # restart, a lost stream); a dropped sample or two keeps it. None: twice
    # the largest lag
    max_gap_ms: float | None = Field(default=None, gt=0)

    @model_validator(mode="after")
    def _positive_distinct_lags(self) -> TemporalSpec:
        lags = self.lags_ms
        if not all(math.isfinite(v) and v > 0 for v in lags) or len(set(lags)) != len(lags):
            raise ValueError("temporal.lags_ms must be distinct, finite and positive (milliseconds)")
        if lags and self.max_gap_ms is not None and self.max_gap_ms < max(lags):
            raise ValueError("temporal.max_gap_ms must be at least the largest lag, or null (twice the largest lag)")
        return self

    @property
    def enabled(self) -> bool:
        return bool(self.lags_ms)

    @property
    def lags_ns(self) -> tuple[int, ...]:
        return tuple(int(round(v * 1e6)) for v in self.lags_ms)

    @property
    def max_gap_ns(self) -> int:
        gap_ms = self.max_gap_ms if self.max_gap_ms is not None else 2.0 * max(self.lags_ms, default=0.0)
        return int(round(gap_ms * 1e6))


#: each cable map's terms, in ``dataset.actuation.cable_design`` order (``FeatureSpec.cable_map``)
CABLE_TERMS = {
    "linear": ("1", "T_1 - T_2 (N)", "T_1 + T_2 (N)", "u_1 - u_2 (m)"),
    "tension_cubic": ("1", "T_1 - T_2 (N)", "T_1 + T_2 (N)", "u_1 - u_2 (m)", "(T_1 - T_2)^3 (N^3)"),
}


class FeatureSpec(Section):
    """Which features a sample's wavelengths become (``dataset.features``).

    Stored in dataset.json and in every model's metadata, so the online runner
    computes exactly what the model was trained on.
    """

    # the paper: the raw peak wavelengths, nm, one per channel
    raw: bool = True
    # per channel, 1e6 * (ln lambda - mean over the node's fibres of ln lambda):
    # the node's bending strain (times 1 - p_e) plus a constant; temperature and
    # axial strain, common to a node's fibres, cancel
    differential: bool = False
    # per node, the differential strain projected on x and y of the sensor's
    # cross-section (fibres at fibre_angles_deg): the bending vector, ppm
    bending: bool = False
    # per node, the bending vector divided by the profile's norm
    # N = sqrt(sum over nodes of bx^2 + by^2 + shape_eps_ppm^2), plus N itself
    # (bend_norm_ppm): the shape of the curvature profile, which free bending
    # keeps whatever the cable tension (it goes as 1/EI(s)) and a contact changes
    shape: bool = False
    # keeps the profile finite (and quiet) near straight, ppm
    shape_eps_ppm: float = Field(default=300.0, gt=0)
    # angle of each fibre about the CM's axis; empty: evenly spaced from 0
    fibre_angles_deg: tuple[float, ...] = ()
    # per channel, in channel order: the unstrained wavelength, nm. Set: the
    # differential, bending and shape features use ln(lambda / lambda_ref), so a
    # grating's own base wavelength (a static per-node offset) cancels. Unset:
    # ln(lambda / 1550 nm). align fits it from the offline sessions' first
    # align.reference_window_s seconds when a non-raw feature is asked for
    reference_wavelength_nm: tuple[float, ...] | None = None
    # causal changes of the shape or bending features over the last lags_ms,
    # appended after the per-sample features (dataset.temporal); off by default
    temporal: TemporalSpec = TemporalSpec()
    # actuation inputs: the motor state (/cm/motors/state, data/interim/motors.parquet)
    # that align merges onto each FBG sample, the latest at or before it within
    # actuation_tolerance_s (a sample without one is dropped and counted). Off (the
    # paper, and the default): FBG only. The live runner refuses a model with it
    # on, since its packets carry FBG channels only; sonify and demo replay a
    # recording's motors with it (docs/labels.md, docs/online.md)
    actuation: bool = False
    # which signals: "position" (position_<m>_m per motor), "tension" (tension_<m>_n
    # per motor), "bend" (the commanded bend (u_1 - u_2) / (2 r), rad, of the first
    # two motors, the first pulling toward +angle; r = actuation_lever_arm_mm),
    # "tension_balance" (tension_diff_n = T_1 - T_2 and tension_sum_n = T_1 + T_2),
    # "cable_residual" (dataset.actuation.cable_residuals: per node, the bending the
    # cables alone do not explain, by a linear map from [1, T_1 - T_2, T_1 + T_2,
    # u_1 - u_2] that align fits on the offline free-sweep sessions; then the
    # residuals' profile and norm, as the shape features)
    actuation_signals: tuple[Literal["position", "tension", "bend", "tension_balance", "cable_residual"], ...] = ("position", "tension")
    actuation_tolerance_s: float = Field(default=0.005, gt=0)
    # who reads the actuation inputs: "all" (the detector and the location and
    # force regressors; a sample without a motor state is dropped), or
    # "regressors" (only they: the detector stays FBG-only and keeps every
    # sample; a sample without a motor state gets no location or force)
    actuation_for: Literal["all", "regressors"] = "all"
    # the cables' lever arm about the CM's axis, for "bend" (the rig's sim.cables.lever_arm_mm)
    actuation_lever_arm_mm: float = Field(default=2.5, gt=0)
    # "cable_residual"'s map's terms (dataset.actuation.cable_design): "linear",
    # [1, T_1 - T_2 (N), T_1 + T_2 (N), u_1 - u_2 (m)]; "tension_cubic", those and
    # (T_1 - T_2)^3 (N^3): the free-motion bending is not linear in the tension
    # difference to within the contact's share (docs/labels.md)
    cable_map: Literal["linear", "tension_cubic"] = "linear"
    # "cable_residual"'s map, fitted by align (never given by hand): one row per
    # term of cable_map, one column per bending component n<k>_bend_{x,y}_ppm
    cable_model: tuple[tuple[float, ...], ...] | None = None

    @model_validator(mode="after")
    def _actuation_signals(self) -> FeatureSpec:
        if self.actuation and not self.actuation_signals:
            raise ValueError("actuation_signals is empty while actuation is on: name position, tension, bend or tension_balance, or set actuation false")
        if len(set(self.actuation_signals)) != len(self.actuation_signals):
            raise ValueError(f"actuation_signals {list(self.actuation_signals)} names a signal twice")
        return self

    @model_validator(mode="after")
    def _cable_model_terms(self) -> FeatureSpec:
        terms = len(CABLE_TERMS[self.cable_map])
        if self.cable_model is not None and len(self.cable_model) != terms:
            raise ValueError(
                f"cable_model has {len(self.cable_model)} rows but cable_map {self.cable_map!r} has {terms} terms; "
                "refit it (dvc repro align)"
            )
        return self

    @model_validator(mode="after")
    def _positive_reference(self) -> FeatureSpec:
        ref = self.reference_wavelength_nm
        if ref is not None and not all(math.isfinite(v) and v > 0 for v in ref):
            raise ValueError("reference_wavelength_nm must be finite and positive, one per channel")
        t = self.temporal
        if t.enabled and not getattr(self, t.of):
            raise ValueError(f"temporal.of is {t.of!r} but {t.of} is false; set {t.of}: true or choose the other base")
        return self

    @property
    def detector_actuation(self) -> bool:
        """Whether the collision detector itself reads the actuation inputs."""
        return self.actuation and self.actuation_for == "all"

    @property
    def regressor_actuation(self) -> bool:
        """Whether only the location and force regressors read them (the detector FBG-only)."""
        return self.actuation and self.actuation_for == "regressors"

    def dump(self) -> dict[str, Any]:
        """The spec as dataset.json and the models' metadata store it: fields
        that are unset or mean what every earlier spec meant (cable_model
        None; cable_map "linear"; actuation_for "all", or with actuation off)
        left out, so such a spec reads as before."""
        exclude = {
            k for k, unset in (
                ("cable_model", self.cable_model is None), ("cable_map", self.cable_map == "linear"),
                ("actuation_for", self.actuation_for == "all" or not self.actuation),
            ) if unset
        }
        return self.model_dump(mode="json", exclude=exclude or None)

    @property
    def cable_residual(self) -> bool:
        """Whether the actuation inputs include the cable residuals (fitted by align)."""
        return self.actuation and "cable_residual" in self.actuation_signals

    @property
    def uses_log(self) -> bool:
        """Whether any feature is computed from ln(lambda / lambda_ref) (all but raw)."""
        return self.differential or self.bending or self.shape


class OffsetConfig(Section):
    """Camera clock offset (and drift) by cross-correlation of an image signal
    (the CM's centroid) with an FBG signal (the bending)."""

    estimate: bool = True
    max_lag_s: float = Field(default=0.5, gt=0)
    coarse_step_s: float = Field(default=0.005, gt=0)
    fine_step_s: float = Field(default=0.0005, gt=0)
    # the image signal is fitted by a polynomial of this degree in the FBG signal
    poly_degree: int = Field(default=3, ge=1, le=7)
    # below this correlation R of the fit the estimate is not trusted: fixed_offset_s is used
    min_correlation: float = Field(default=0.8, ge=0, le=1)
    # fit a linear drift from per-window lags
    drift: bool = True
    drift_windows: int = Field(default=4, ge=2)
    # searched around the session's lag, per window
    drift_search_s: float = Field(default=0.05, gt=0)
    # a fitted drift beyond this is refused (the session's single lag is kept)
    max_drift_ppm: float = Field(default=1000.0, gt=0)
    # camera stamp minus scene time assumed when not estimated (or the estimate fails)
    fixed_offset_s: float = 0.0


class AlignConfig(Section):
    # an FBG sample with no valid camera label this close is dropped (and counted)
    tolerance_s: float = Field(gt=0)
    # "nearest": the frame closest in time (frames are instants; this halves the
    # worst-case error); "backward": the latest frame at or before the sample
    direction: Literal["nearest", "backward"] = "nearest"
    offset: OffsetConfig = OffsetConfig()
    features: FeatureSpec = FeatureSpec()
    # features.reference_wavelength_nm, when not given and a non-raw feature is
    # asked for: per channel, the median over each offline session's first
    # reference_window_s seconds (the CM straight and free; refused if labelled
    # in collision), averaged over the offline sessions; never the unseen ones
    reference_window_s: float = Field(default=0.5, gt=0)

    @model_validator(mode="after")
    def _fine_below_coarse(self) -> AlignConfig:
        if self.offset.fine_step_s > self.offset.coarse_step_s:
            raise ValueError("align.offset.fine_step_s must not exceed align.offset.coarse_step_s")
        return self
