"""Per-sample features from one sample's FBG wavelengths, and nothing else.

The offline dataset and the online runner (1 kHz, one packet at a time) both
call :func:`make_transform`, so a model sees the same numbers in both. Pure
numpy; the transform is a linear map of ``ln(wavelength)`` prepared once, so a
single row costs a few microseconds.

Channel names are ``f<fibre>_n<node>`` (docs/architecture.md); the differential
and bending features group channels by node.
"""

from __future__ import annotations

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


def _log_maps(spec: FeatureSpec, channel_names: Sequence[str]) -> tuple[np.ndarray | None, list[str]]:
    """The (C, F) matrix that maps ``1e6 ln(wavelength)`` to the non-raw features, and their names."""
    if not (spec.differential or spec.bending):
        return None, []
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
    if spec.bending:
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
            names += [f"n{n}_bend_x_ppm", f"n{n}_bend_y_ppm"]
        cols.append(diff @ bend)
    return 1e6 * np.concatenate(cols, axis=1), names


def feature_names(spec: FeatureSpec | Mapping[str, Any], channel_names: Sequence[str]) -> list[str]:
    """Column names of the features, in the transform's order."""
    s = as_spec(spec)
    raw = list(channel_names) if s.raw else []
    return raw + _log_maps(s, channel_names)[1]


def make_transform(spec: FeatureSpec | Mapping[str, Any], channel_names: Sequence[str]) -> Transform:
    """``f(wavelength_nm) -> features``: (n, C) or (C,) in, (n, F) float64 out.

    A lost peak (NaN) gives NaN in the raw column and in every feature of its node.
    """
    s = as_spec(spec)
    names = list(channel_names)
    if not names:
        raise DatasetError("no FBG channels: the feature transform needs at least one")
    if not (s.raw or s.differential or s.bending):
        raise DatasetError("align.features selects no features: enable raw, differential or bending")
    c = len(names)
    m, _ = _log_maps(s, names)
    depends = None if m is None else (m != 0).astype(np.float64)
    raw = s.raw

    def transform(wavelength_nm: np.ndarray) -> np.ndarray:
        w = np.asarray(wavelength_nm, dtype=np.float64)
        if w.ndim == 1:
            w = w[None, :]
        if w.ndim != 2 or w.shape[1] != c:
            raise DatasetError(f"feature transform expects {c} channels {names}, got shape {np.shape(wavelength_nm)}")
        if m is None:
            return w.copy()
        with np.errstate(invalid="ignore", divide="ignore"):
            # relative to a fixed reference: the maps cancel it exactly (their
            # columns sum to zero per node) and it keeps the differences exact
            lw = np.log(w * _INV_REF_NM)
        bad = ~np.isfinite(lw)
        if bad.any():
            lw = np.where(bad, 0.0, lw)
            out = lw @ m
            out[(bad @ depends) > 0] = np.nan
        else:
            out = lw @ m
        return np.concatenate([w, out], axis=1) if raw else out

    return transform


def compute(wavelength_nm: np.ndarray, spec: FeatureSpec | Mapping[str, Any], channel_names: Sequence[str]) -> np.ndarray:
    """Features of many samples at once: ``make_transform(spec, channel_names)(wavelength_nm)``."""
    return make_transform(spec, channel_names)(wavelength_nm)
