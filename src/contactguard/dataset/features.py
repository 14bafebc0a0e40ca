"""Per-sample features from one sample's FBG wavelengths, and nothing else.

The offline dataset and the online runner (1 kHz, one packet at a time) both
call :func:`make_transform`, so a model sees the same numbers in both. Pure
numpy; the transform is a linear map of ``ln(wavelength)`` prepared once, so a
single row costs a few microseconds.

Channel names are ``f<fibre>_n<node>`` (docs/architecture.md); the differential,
bending and shape features group channels by node. With the spec's
``reference_wavelength_nm`` they use ``ln(lambda / lambda_ref)`` per channel, so
the gratings' own base wavelengths cancel (:func:`fit_reference` estimates it).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from contactguard.dataset.config import FeatureSpec
from contactguard.errors import DatasetError

_CHANNEL = re.compile(r"^f(\d+)_n(\d+)$")

Transform = Callable[[np.ndarray], np.ndarray]
_INV_REF_NM = 1.0 / 1550.0


def as_spec(spec: FeatureSpec | Mapping[str, Any]) -> FeatureSpec:
    """A FeatureSpec from itself or from its dict (as stored in dataset.json and model metadata)."""
    if isinstance(spec, FeatureSpec):
        return spec
    try:
        return FeatureSpec.model_validate(dict(spec))
    except Exception as err:
        raise DatasetError(f"feature spec {dict(spec)!r} is not valid: {str(err).splitlines()[0]}") from None


def parse_channel(name: str) -> tuple[int, int]:
    """``"f1_n2"`` -> ``(1, 2)`` (fibre, node)."""
    m = _CHANNEL.match(name)
    if not m:
        raise DatasetError(f"channel {name!r} is not named f<fibre>_n<node>; differential and bending features need that layout")
    return int(m.group(1)), int(m.group(2))


def _layout(channel_names: Sequence[str]) -> tuple[list[int], list[int], list[int]]:
    parsed = [parse_channel(c) for c in channel_names]
    fibres = sorted({f for f, _ in parsed})
    nodes = sorted({n for _, n in parsed})
    by_node = {n: [f for f, nn in parsed if nn == n] for n in nodes}
    for n, fs in by_node.items():
        if len(fs) < 2:
            raise DatasetError(f"node n{n} has {len(fs)} fibre(s) in {list(channel_names)}; differential features need at least 2 per node")
    return [f for f, _ in parsed], [n for _, n in parsed], nodes if fibres else []


def _log_maps(spec: FeatureSpec, channel_names: Sequence[str]) -> tuple[np.ndarray | None, list[str], slice | None]:
    """The (C, L) matrix that maps ``1e6 ln(wavelength / reference)`` to the linear
    non-raw features, their names, and where the bending vector sits among its
    columns (for the shape features; appended, unnamed, when bending is not asked for)."""
    if not spec.uses_log:
        return None, [], None
    fib, nod, nodes = _layout(channel_names)
    c = len(channel_names)
    diff = np.zeros((c, c))  # column j: channel j minus its node's mean
    for j in range(c):
        same = [i for i in range(c) if nod[i] == nod[j]]
        diff[same, j] -= 1.0 / len(same)
        diff[j, j] += 1.0
    cols: list[np.ndarray] = []
    names: list[str] = []
    if spec.differential:
        cols.append(diff)
        names += [f"{ch}_diff_ppm" for ch in channel_names]
    bend_at = None
    if spec.bending or spec.shape:
        n_fibres = max(fib) + 1
        angles = np.deg2rad(np.asarray(spec.fibre_angles_deg or [360.0 * k / n_fibres for k in range(n_fibres)], float))
        if angles.size < n_fibres:
            raise DatasetError(f"align.features.fibre_angles_deg has {angles.size} angles for {n_fibres} fibres")
        bend = np.zeros((c, 2 * len(nodes)))
        for k, n in enumerate(nodes):
            members = [i for i in range(c) if nod[i] == n]
            for i in members:
                # least-squares bending vector of the node's differential strains
                bend[i, 2 * k] = 2.0 / len(members) * np.cos(angles[fib[i]])
                bend[i, 2 * k + 1] = 2.0 / len(members) * np.sin(angles[fib[i]])
        first = sum(x.shape[1] for x in cols)
        bend_at = slice(first, first + bend.shape[1])
        if spec.bending:
            names += [f"n{n}_bend_{a}_ppm" for n in nodes for a in "xy"]
        cols.append(diff @ bend)
    return 1e6 * np.concatenate(cols, axis=1), names, bend_at


def _shape_names(channel_names: Sequence[str]) -> list[str]:
    nodes = sorted({n for _, n in (parse_channel(c) for c in channel_names)})
    return [f"n{n}_shape_{a}" for n in nodes for a in "xy"] + ["bend_norm_ppm"]


def sample_feature_names(spec: FeatureSpec | Mapping[str, Any], channel_names: Sequence[str]) -> list[str]:
    """Column names of the per-sample features, in the transform's order: raw, differential, bending, shape."""
    s = as_spec(spec)
    raw = list(channel_names) if s.raw else []
    shape = _shape_names(channel_names) if s.shape else []
    return raw + _log_maps(s, channel_names)[1] + shape


def temporal_base(spec: FeatureSpec | Mapping[str, Any], channel_names: Sequence[str]) -> slice:
    """Where the temporal features' base (``temporal.of``) sits among the per-sample features."""
    s = as_spec(spec)
    names = sample_feature_names(s, channel_names)
    if s.temporal.of == "shape":
        base = _shape_names(channel_names)
    else:
        base = [n for n in _log_maps(s, channel_names)[1] if "_bend_" in n]
    first = names.index(base[0])
    return slice(first, first + len(base))


def temporal_names(spec: FeatureSpec | Mapping[str, Any], channel_names: Sequence[str]) -> list[str]:
    """``<base>_d<lag>ms`` per lag (in ``lags_ms`` order), per base feature; empty when off."""
    s = as_spec(spec)
    if not s.temporal.enabled:
        return []
    base = sample_feature_names(s, channel_names)[temporal_base(s, channel_names)]
    return [f"{b}_d{lag:g}ms" for lag in s.temporal.lags_ms for b in base]


def feature_names(spec: FeatureSpec | Mapping[str, Any], channel_names: Sequence[str]) -> list[str]:
    """Column names of all features: the per-sample ones, then the temporal ones."""
    return sample_feature_names(spec, channel_names) + temporal_names(spec, channel_names)


def make_transform(spec: FeatureSpec | Mapping[str, Any], channel_names: Sequence[str]) -> Transform:
    """``f(wavelength_nm) -> features``: (n, C) or (C,) in, (n, F) float64 out.

    A lost peak (NaN) gives NaN in its raw column and in every differential and
    bending feature of its node; the shape features (and ``bend_norm_ppm``) of
    every node are NaN when any node's bending is, since they share its norm.
    """
    s = as_spec(spec)
    names = list(channel_names)
    if not names:
        raise DatasetError("no FBG channels: the feature transform needs at least one")
    if not (s.raw or s.uses_log):
        raise DatasetError("align.features selects no features: enable raw, differential, bending or shape")
    c = len(names)
    m, linear_names, bend_at = _log_maps(s, names)
    if s.reference_wavelength_nm is None:
        inv_ref = np.full(c, _INV_REF_NM)
    else:
        if len(s.reference_wavelength_nm) != c:
            raise DatasetError(
                f"align.features.reference_wavelength_nm has {len(s.reference_wavelength_nm)} values for {c} channels {names}; give one per channel, in channel order"
            )
        inv_ref = 1.0 / np.asarray(s.reference_wavelength_nm, dtype=np.float64)
    depends = None if m is None else (m != 0).astype(np.float64)
    # one more column, the sum of the logs: a lost peak (NaN) shows in it, so the
    # common case needs no extra pass over the row
    m1 = None if m is None else np.concatenate([m, np.ones((c, 1))], axis=1)
    raw = s.raw
    n_linear = len(linear_names)  # public linear columns; the rest of m is the bending for shape only
    shape = s.shape
    eps2 = float(s.shape_eps_ppm) ** 2

    def transform(wavelength_nm: np.ndarray) -> np.ndarray:
        w = np.asarray(wavelength_nm, dtype=np.float64)
        if w.ndim == 1:
            w = w[None, :]
        if w.ndim != 2 or w.shape[1] != c:
            raise DatasetError(f"feature transform expects {c} channels {names}, got shape {np.shape(wavelength_nm)}")
        if m is None:
            return w.copy()
        with np.errstate(invalid="ignore", divide="ignore"):
            # relative to the reference: a grating's base wavelength cancels, and
            # the logs stay small, so the differences keep their precision
            lw = np.log(w * inv_ref)
        out = lw @ m1
        total = out[:, -1]
        if not (math.isfinite(total[0]) if total.shape[0] == 1 else np.isfinite(total).all()):
            bad = ~np.isfinite(lw)
            out = np.where(bad, 0.0, lw) @ m
            out[(bad @ depends) > 0] = np.nan
        parts = [w] if raw else []
        if n_linear:
            parts.append(out[:, :n_linear])
        if shape:
            b = out[:, bend_at]
            norm = np.sqrt(np.einsum("ij,ij->i", b, b)[:, None] + eps2)
            parts.append(b / norm)
            parts.append(norm)
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)

    return transform


RowTransform = Callable[[np.ndarray], None]


def make_row_transform(spec: FeatureSpec | Mapping[str, Any], channel_names: Sequence[str], out: np.ndarray) -> RowTransform:
    """``f(wavelength_nm)``: one sample's (C,) wavelengths into ``out`` ((F,)
    float64, the per-sample features of :func:`make_transform`), without
    allocating: the online detector's hot path.

    The same maps as :func:`make_transform`, computed with preallocated
    buffers; equal to it within float64 rounding of a sum's order (a few
    1e-16 relative). A row with a lost peak (NaN) goes through
    :func:`make_transform` itself.
    """
    s = as_spec(spec)
    names = list(channel_names)
    general = make_transform(s, names)  # validates the spec and the layout
    c = len(names)
    n_out = len(sample_feature_names(s, names))
    if out.shape != (n_out,) or out.dtype != np.float64:
        raise DatasetError(f"row transform: out must be float64 of shape ({n_out},), got {out.dtype} {out.shape}")
    m, linear_names, bend_at = _log_maps(s, names)
    if m is None:

        def raw_only(wavelength_nm: np.ndarray) -> None:
            out[:] = wavelength_nm

        return raw_only
    inv_ref = np.full(c, _INV_REF_NM) if s.reference_wavelength_nm is None else 1.0 / np.asarray(s.reference_wavelength_nm, dtype=np.float64)
    m1 = np.ascontiguousarray(np.concatenate([m, np.ones((c, 1))], axis=1))
    lw = np.zeros(c)
    lin = np.zeros(m1.shape[1])
    n_raw = c if s.raw else 0
    n_linear = len(linear_names)
    lin_public = lin[:n_linear]
    bend = lin[bend_at] if s.shape else None
    out_raw, out_linear, out_shape = out[:n_raw], out[n_raw : n_raw + n_linear], out[n_raw + n_linear : n_out - 1]
    eps2 = float(s.shape_eps_ppm) ** 2
    sqrt, isfinite = math.sqrt, math.isfinite
    multiply, log, dot, divide = np.multiply, np.log, np.dot, np.divide

    def row(wavelength_nm: np.ndarray) -> None:
        if wavelength_nm.shape != (c,):
            raise DatasetError(f"row transform expects {c} channels {names}, got shape {np.shape(wavelength_nm)}")
        multiply(wavelength_nm, inv_ref, out=lw)
        with np.errstate(invalid="ignore", divide="ignore"):
            log(lw, out=lw)
        dot(lw, m1, out=lin)
        if not isfinite(lin[-1]):
            out[:] = general(wavelength_nm)[0]
            return
        if n_raw:
            out_raw[:] = wavelength_nm
        if n_linear:
            out_linear[:] = lin_public
        if bend is not None:
            norm = sqrt(float(dot(bend, bend)) + eps2)
            divide(bend, norm, out=out_shape)
            out[n_out - 1] = norm

    return row


def compute(wavelength_nm: np.ndarray, spec: FeatureSpec | Mapping[str, Any], channel_names: Sequence[str]) -> np.ndarray:
    """Per-sample features of many samples at once: ``make_transform(spec, channel_names)(wavelength_nm)``."""
    return make_transform(spec, channel_names)(wavelength_nm)


def compute_stream(
    t_ns: np.ndarray, wavelength_nm: np.ndarray, spec: FeatureSpec | Mapping[str, Any], channel_names: Sequence[str]
) -> np.ndarray:
    """All features (:func:`feature_names`) of one stream's samples, in time order:
    the per-sample transform, then the temporal features over ``t_ns`` (int64, ns).

    ``t_ns`` must hold every sample of the stream the features are for (the
    online runner sees them all), not only the labelled ones: a temporal
    feature's reference can be an unlabelled sample.
    """
    from contactguard.dataset.temporal import temporal_deltas

    s = as_spec(spec)
    per_sample = make_transform(s, channel_names)(wavelength_nm) if len(wavelength_nm) else np.empty((0, len(sample_feature_names(s, channel_names))))
    if not s.temporal.enabled:
        return per_sample
    t = np.asarray(t_ns, dtype=np.int64)
    if t.shape != (per_sample.shape[0],):
        raise DatasetError(f"temporal features: {t.size} timestamps for {per_sample.shape[0]} samples; give one t_ns per sample")
    deltas = temporal_deltas(t, per_sample[:, temporal_base(s, channel_names)], s.temporal.lags_ns, s.temporal.max_gap_ns)
    return np.concatenate([per_sample, deltas], axis=1)
