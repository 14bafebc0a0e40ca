"""The camera's clock offset (and drift) against the FBG clock, by cross-correlation.

Two signals of the CM's bending, one from each sensor:

* image: the centroid of the CM's own pixels per valid frame (labels table
  ``cm_cx_px, cm_cy_px``), projected on its principal axis over the session;
* FBG: the common-mode-free (differential) strain of every channel,
  projected on its first principal component: temperature and axial strain
  cancel, what is left is the bend.

Both are monotonic in the bend, so the fit of one by a cubic polynomial of
the other peaks when the camera's stamps are shifted by the camera's offset.
Only frames without a collision take part: there the whole CM is visible and
its centroid a clean function of its shape. The lag is searched on a coarse
grid, refined on a fine one and interpolated with a parabola; drift is the
slope of per-window lags. Convention, as the
simulator documents it: ``stamp = scene + offset + drift*(scene - first_scene)``;
the correction maps a stamp back to ``stamp - offset - drift*(stamp - first_stamp)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contactguard.dataset.config import FeatureSpec, OffsetConfig
from contactguard.dataset.features import make_transform


@dataclass(frozen=True)
class ClockEstimate:
    offset_ns: int  # camera stamp minus FBG time at the first frame
    drift_ppm: float
    correlation: float  # multiple correlation R of the fit at the session's lag (NaN when not estimated)
    method: str  # "xcorr", "xcorr+drift", "fixed" (config), "fallback" (too little signal)
    windows_used: int = 0
    first_stamp_ns: int = 0

    def corrected(self, stamp_ns: np.ndarray) -> np.ndarray:
        """Camera stamps mapped onto the FBG clock."""
        s = np.asarray(stamp_ns, np.int64)
        shift = self.offset_ns + self.drift_ppm * 1e-6 * (s - self.first_stamp_ns)
        return s - np.round(shift).astype(np.int64)


def principal_signal(x: np.ndarray) -> np.ndarray:
    """Rows of ``x`` (n, k) projected on their first principal axis (centred)."""
    xc = x - x.mean(axis=0)
    if xc.shape[1] == 1:
        return xc[:, 0]
    # the axis from a subsample is enough and keeps this fast for long sessions
    step = max(1, xc.shape[0] // 5000)
    _, _, vt = np.linalg.svd(xc[::step], full_matrices=False)
    return xc @ vt[0]


def fbg_bending_signal(wavelength_nm: np.ndarray, channel_names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """``(keep, signal)``: rows without a lost peak, and their bending signal."""
    diff = make_transform(FeatureSpec(raw=False, differential=True), channel_names)(wavelength_nm)
    keep = np.isfinite(diff).all(axis=1)
    if keep.sum() < 3:
        return keep, np.zeros(int(keep.sum()))
    return keep, principal_signal(diff[keep])


def image_signal(cx: np.ndarray, cy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(keep, signal)``: frames with a CM centroid, and the centroid on its principal axis."""
    keep = np.isfinite(cx) & np.isfinite(cy)
    if keep.sum() < 3:
        return keep, np.zeros(int(keep.sum()))
    return keep, principal_signal(np.stack([cx[keep], cy[keep]], axis=1))


def _fit_at(
    lags_s: np.ndarray, t_cam_s: np.ndarray, cam: np.ndarray, t_fbg_s: np.ndarray, fbg: np.ndarray, degree: int
) -> np.ndarray:
    """Multiple correlation R of cam(t) with a polynomial of fbg(t - lag), per lag.

    The image and FBG signals are both monotonic in the bend but not linear in
    each other (a centroid moves like a sine of the bend angle), so a plain
    correlation peaks broadly; fitting the map sharpens the peak. The same
    camera samples serve every lag.
    """
    lo, hi = t_fbg_s[0] + lags_s.max(), t_fbg_s[-1] + lags_s.min()
    inside = (t_cam_s >= lo) & (t_cam_s <= hi)
    if inside.sum() < degree + 3:
        return np.full(lags_s.shape, np.nan)
    tc, c = t_cam_s[inside], cam[inside]
    c = c - c.mean()
    total = float(c @ c)
    out = np.full(lags_s.shape, np.nan)
    if total <= 0:
        return out
    for i, lag in enumerate(lags_s):
        f = np.interp(tc - lag, t_fbg_s, fbg)
        sd = f.std()
        if sd <= 0:
            continue
        design = np.vander((f - f.mean()) / sd, degree + 1)
        coef, *_ = np.linalg.lstsq(design, c, rcond=None)
        resid = c - design @ coef
        out[i] = np.sqrt(max(0.0, 1.0 - float(resid @ resid) / total))
    return out


def estimate_lag(
    t_cam_s: np.ndarray,
    cam: np.ndarray,
    t_fbg_s: np.ndarray,
    fbg: np.ndarray,
    centre_s: float,
    half_width_s: float,
    coarse_step_s: float,
    fine_step_s: float,
    degree: int = 3,
) -> tuple[float, float]:
    """``(lag_s, R)`` maximising the fit R within ``centre_s ± half_width_s``."""
    coarse = np.arange(centre_s - half_width_s, centre_s + half_width_s + coarse_step_s / 2, coarse_step_s)
    rc = _fit_at(coarse, t_cam_s, cam, t_fbg_s, fbg, degree)
    if not np.isfinite(rc).any():
        return centre_s, float("nan")
    best = coarse[int(np.nanargmax(rc))]
    fine = np.arange(best - coarse_step_s, best + coarse_step_s + fine_step_s / 2, fine_step_s)
    rf = _fit_at(fine, t_cam_s, cam, t_fbg_s, fbg, degree)
    if not np.isfinite(rf).any():
        return float(best), float(np.nanmax(rc))
    i = int(np.nanargmax(rf))
    lag = float(fine[i])
    if 0 < i < len(fine) - 1 and np.all(np.isfinite(rf[i - 1 : i + 2])):
        # parabola through the peak and its neighbours
        a, b, c = rf[i - 1], rf[i], rf[i + 1]
        den = a - 2 * b + c
        if den < 0:
            lag += 0.5 * (a - c) / den * fine_step_s
    return lag, float(rf[i])


def estimate_clock(
    cam_t_ns: np.ndarray,
    cam_signal: np.ndarray,
    fbg_t_ns: np.ndarray,
    fbg_signal: np.ndarray,
    cfg: OffsetConfig,
) -> ClockEstimate:
    """The camera clock's offset (and drift) from the two bending signals."""
    first = int(cam_t_ns[0]) if len(cam_t_ns) else 0
    fixed = ClockEstimate(int(round(cfg.fixed_offset_s * 1e9)), 0.0, float("nan"), "fixed", 0, first)
    if not cfg.estimate:
        return fixed
    if len(cam_t_ns) < 10 or len(fbg_t_ns) < 10:
        return ClockEstimate(fixed.offset_ns, 0.0, float("nan"), "fallback", 0, first)
    # seconds from a common origin keep float64 exact to well below a microsecond
    t0 = int(fbg_t_ns[0])
    tc = (np.asarray(cam_t_ns, np.int64) - t0) / 1e9
    tf = (np.asarray(fbg_t_ns, np.int64) - t0) / 1e9
    deg = cfg.poly_degree
    lag, r = estimate_lag(tc, cam_signal, tf, fbg_signal, cfg.fixed_offset_s, cfg.max_lag_s, cfg.coarse_step_s, cfg.fine_step_s, deg)
    if not np.isfinite(r) or abs(r) < cfg.min_correlation:
        return ClockEstimate(fixed.offset_ns, 0.0, abs(r) if np.isfinite(r) else float("nan"), "fallback", 0, first)
    offset_s, drift, used, method = lag, 0.0, 0, "xcorr"
    if cfg.drift:
        edges = np.linspace(0, len(tc), cfg.drift_windows + 1).round().astype(int)
        centres, lags, weights = [], [], []
        for a, b in zip(edges[:-1], edges[1:]):
            if b - a < 10:
                continue
            lw, rw = estimate_lag(
                tc[a:b], cam_signal[a:b], tf, fbg_signal, lag, cfg.drift_search_s,
                min(cfg.coarse_step_s, cfg.drift_search_s / 4), cfg.fine_step_s, deg,
            )
            if np.isfinite(rw) and abs(rw) >= cfg.min_correlation:
                centres.append(tc[a:b].mean() - tc[0])
                lags.append(lw)
                weights.append(abs(rw))
        if len(lags) >= 2:
            slope, intercept = np.polyfit(np.asarray(centres), np.asarray(lags), 1, w=np.asarray(weights))
            # a clock drifting faster than this is a bad window, not a clock
            if abs(slope) * 1e6 <= cfg.max_drift_ppm:
                offset_s, drift, used, method = float(intercept), float(slope) * 1e6, len(lags), "xcorr+drift"
    return ClockEstimate(int(round(offset_s * 1e9)), drift, abs(r), method, used, first)
