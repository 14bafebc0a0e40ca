"""The online detector's per-sample features and temporal window as one
numba-compiled kernel: the hot path of ``Detector.step``.

:func:`~contactguard.dataset.features.make_row_transform` plus
:class:`~contactguard.dataset.temporal.TemporalWindow` are the pure-numpy
reference: a dozen small numpy calls per sample, which inside the 1 kHz loop
run with cold caches between samples (docs/online.md). :class:`RowKernel`
does the same arithmetic in one compiled call into preallocated buffers:

- the per-sample features: ``1e6 ln(wavelength / reference)`` through the
  linear map of ``features._log_maps`` (with the column of ones whose sum
  shows a lost peak), the raw wavelengths, then the bending vector divided
  by its norm; a lost peak (NaN, inf, <= 0) gives NaN exactly where
  ``make_transform`` does;
- the temporal deltas: the same ring buffer, segment and reference rules as
  ``TemporalWindow`` (and so as the batch ``temporal_deltas``);
- the row cast to the predictor's input (float32), so no numpy copy is left.

Sums run in a fixed loop order rather than BLAS's, so the features equal the
numpy path's within float64 rounding (about 1e-13 ppm), far inside the 1e-9
the runner's tests ask of the batch features. The kernel is compiled on this
machine (numba's ``cache=True``, beside this module, never in a model
folder) and called once at construction, so the compile or cache read is
paid at load, never on the first sample. :data:`AVAILABLE` is False when
numba cannot be imported; the detector then keeps the numpy path.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from contactguard.dataset.config import FeatureSpec
from contactguard.errors import DatasetError

try:
    from numba import njit
except ImportError:  # the numpy path stays the reference and the fallback
    njit = None

AVAILABLE = njit is not None

# The kernel takes few arguments, because numba's dispatcher checks each one's
# type on every call, and in the loop (cold caches after the 0.9 ms wait)
# that costs about 0.25 us an argument: the constants and scratch go in one
# float64 array ``fp``, the layout and the window's state in one int64 ``ip``.
# ip: the layout, then the state (samples stored since the segment started,
# the last valid t_ns, one reference per lag), then the lags (ns)
_N_CH, _N_RAW, _N_LINEAR, _BEND0, _N_BEND, _N_SAMPLE, _BASE0, _N_BASE, _MAX_GAP, _N_LAGS, _N_COLS, _N, _LAST_T, _REFS = range(14)
# fp: eps^2, then 1 / reference (C), then the (C, n_cols) map row by row, then scratch: the logs (C), the linear columns (n_cols)
_EPS2, _INV_REF = 0, 1


def _features_step(w, t_ns, fp, ip, row, times, xs, x):  # noqa: ANN001, ANN202 (numba types)
    """One sample ``w`` ((C,), nm) at ``t_ns`` into ``row`` (float64, all
    features) and ``x`` (the predictor's input). Returns 0; or, without
    changing anything, -1 when the ring buffer must grow first, -2 when ``w``
    does not have C values."""
    c = w.shape[0]
    if c != ip[_N_CH]:
        return -2
    n_cols = ip[_N_COLS]  # the linear columns, then the sum of the logs
    n_lags = ip[_N_LAGS]
    refs = _REFS
    lags = _REFS + n_lags
    inv_ref = fp[_INV_REF : _INV_REF + c]
    m0 = _INV_REF + c  # m1[i, j] is fp[m0 + i * n_cols + j]
    lw = fp[m0 + c * n_cols : m0 + c * n_cols + c]
    lin = fp[m0 + c * n_cols + c : m0 + c * n_cols + c + n_cols]
    eps2 = fp[_EPS2]
    st = ip
    n_raw = ip[_N_RAW]
    n_linear = ip[_N_LINEAR]
    n_bend = ip[_N_BEND]
    n_sample = ip[_N_SAMPLE]
    if n_lags:
        # the ring buffer's room is checked before anything is written, so a
        # grow-and-retry sees the same state
        n = st[_N]
        if n and (t_ns - st[_LAST_T] > ip[_MAX_GAP] or t_ns < st[_LAST_T]):
            n = 0
        oldest = n
        for k in range(n_lags):
            r = st[refs + k] if n else 0
            if r < oldest:
                oldest = r
        if n - oldest >= times.shape[0]:
            return -1
    bad = False
    for i in range(c):
        v = np.log(w[i] * inv_ref[i])
        lw[i] = v
        if not np.isfinite(v):
            bad = True
    for j in range(n_cols):
        s = 0.0
        for i in range(c):
            if not bad or np.isfinite(lw[i]):
                s += lw[i] * fp[m0 + i * n_cols + j]
        lin[j] = s
    if bad:
        # a column that depends on a lost channel is NaN (make_transform's rule)
        for j in range(n_cols - 1):
            for i in range(c):
                if not np.isfinite(lw[i]) and fp[m0 + i * n_cols + j] != 0.0:
                    lin[j] = np.nan
                    break
    for i in range(n_raw):
        row[i] = w[i]
    for j in range(n_linear):
        row[n_raw + j] = lin[j]
    if n_bend:
        b0 = ip[_BEND0]
        ss = 0.0
        for j in range(n_bend):
            ss += lin[b0 + j] * lin[b0 + j]
        norm = np.sqrt(ss + eps2)
        at = n_raw + n_linear
        for j in range(n_bend):
            row[at + j] = lin[b0 + j] / norm
        row[n_sample - 1] = norm
    if n_lags:
        base0 = ip[_BASE0]
        nb = ip[_N_BASE]
        ss = 0.0
        for j in range(nb):
            ss += row[base0 + j] * row[base0 + j]
        if not np.isfinite(ss):
            # an invalid sample: NaN deltas, and it is neither a reference nor a segment's end
            for j in range(n_sample, row.shape[0]):
                row[j] = np.nan
        else:
            n = st[_N]
            if n and (t_ns - st[_LAST_T] > ip[_MAX_GAP] or t_ns < st[_LAST_T]):
                n = 0
                for k in range(n_lags):
                    st[refs + k] = 0
            cap = times.shape[0]
            slot = n % cap
            times[slot] = t_ns
            for j in range(nb):
                xs[slot, j] = row[base0 + j]
            n += 1
            st[_N] = n
            st[_LAST_T] = t_ns
            for k in range(n_lags):
                r = st[refs + k]
                target = t_ns - ip[lags + k]
                while r + 1 < n and times[(r + 1) % cap] <= target:
                    r += 1
                st[refs + k] = r
                rs = r % cap
                at = n_sample + k * nb
                for j in range(nb):
                    row[at + j] = xs[slot, j] - xs[rs, j]
    for j in range(row.shape[0]):
        x[j] = row[j]
    return 0


if AVAILABLE:
    _features_step = njit(cache=True, nogil=True)(_features_step)


class RowKernel:
    """Per-sample features (and temporal deltas, when the spec has lags) of
    one sample per :meth:`update`, into ``row`` ((F,) float64, the order of
    ``features.feature_names``) and ``x`` (the predictor's (F,) input), with
    no allocation per sample. Raises :class:`DatasetError` when numba is
    not available (:data:`AVAILABLE`)."""

    def __init__(
        self, spec: FeatureSpec | Mapping[str, Any], channel_names: Sequence[str], row: np.ndarray, x: np.ndarray, capacity: int = 256
    ) -> None:
        from contactguard.dataset.features import _INV_REF_NM, _log_maps, as_spec, feature_names, make_transform, sample_feature_names, temporal_base

        if not AVAILABLE:
            raise DatasetError("the feature kernel needs numba, which cannot be imported here; install numba or use the numpy row transform")
        s = as_spec(spec)
        names = list(channel_names)
        make_transform(s, names)  # validates the spec and the layout with the numpy path's messages
        c = len(names)
        n_all = len(feature_names(s, names))
        n_sample = len(sample_feature_names(s, names))
        if row.shape != (n_all,) or row.dtype != np.float64 or not row.flags.c_contiguous:
            raise DatasetError(f"feature kernel: row must be contiguous float64 of shape ({n_all},), got {row.dtype} {row.shape}")
        if x.shape != (n_all,):
            raise DatasetError(f"feature kernel: the predictor's input has shape {x.shape}; the model's features are {n_all}")
        m, linear_names, bend_at = _log_maps(s, names)
        if m is None:
            m = np.zeros((c, 0))
        m1 = np.concatenate([m, np.ones((c, 1))], axis=1)
        inv_ref = np.full(c, _INV_REF_NM) if s.reference_wavelength_nm is None else 1.0 / np.asarray(s.reference_wavelength_nm, dtype=np.float64)
        scratch = np.zeros(c + m1.shape[1])
        self._fp = np.concatenate([[float(s.shape_eps_ppm) ** 2], inv_ref, m1.ravel(), scratch])
        lags = s.temporal.lags_ns if s.temporal.enabled else ()
        base = temporal_base(s, names) if lags else slice(0, 0)
        shape = s.shape and bend_at is not None
        ip = np.zeros(_REFS + 2 * len(lags), dtype=np.int64)
        ip[_N_CH] = c
        ip[_N_RAW] = c if s.raw else 0
        ip[_N_LINEAR] = len(linear_names)
        ip[_BEND0] = bend_at.start if shape else 0
        ip[_N_BEND] = (bend_at.stop - bend_at.start) if shape else 0
        ip[_N_SAMPLE] = n_sample
        ip[_BASE0] = base.start
        ip[_N_BASE] = base.stop - base.start
        ip[_MAX_GAP] = s.temporal.max_gap_ns if lags else 0
        ip[_N_LAGS] = len(lags)
        ip[_N_COLS] = m1.shape[1]
        ip[_REFS + len(lags) :] = lags
        self._ip = ip
        self._n_lags = len(lags)
        self._times = np.zeros(int(capacity), dtype=np.int64)
        self._xs = np.zeros((int(capacity), max(int(ip[_N_BASE]), 1)))
        self.row, self.x = row, x
        self.update = self._make_update(c, row, x)
        # compile (or read numba's cache) now, not on the first sample, for the
        # buffers the sources hand over as they are: float64 (replay, LSL; a
        # read-only pandas view), float32 and unaligned float64 (the UDP
        # packet's views); then no more compiles: any other buffer is copied
        # into a float64 one (a TypeError from the dispatcher, caught)
        sample = np.full(c, 1550.0) if s.reference_wavelength_nm is None else np.asarray(s.reference_wavelength_nm, dtype=np.float64)
        readonly = sample.copy()
        readonly.flags.writeable = False
        unaligned = np.frombuffer(bytearray(8 * c + 4), dtype=np.float64, count=c, offset=4)
        unaligned[:] = sample
        _features_step.disable_compile(False)
        try:
            for v in (sample, readonly, sample.astype(np.float32), unaligned):
                self.update(v, 0)
        finally:
            _features_step.disable_compile(True)
        self.reset()
        row[:] = 0.0
        x[:] = 0

    def _make_update(self, c: int, row: np.ndarray, x: np.ndarray) -> Any:
        # a closure over locals: in the loop every attribute lookup is a cold miss
        step, fp, ip = _features_step, self._fp, self._ip
        w = np.zeros(c)
        kernel = self
        # set at the first buffer of a type not compiled at load: numba's
        # TypeError costs ~100 us (it formats every signature), and a source
        # hands over the same kind of buffer every time, so copy from then on
        copy_first = False

        def update(wavelength_nm: np.ndarray, t_ns: int) -> None:
            """Take one sample (``wavelength_nm`` (C,), nm; ``t_ns`` device time)."""
            nonlocal copy_first
            r = 1
            if not copy_first:
                try:
                    r = step(wavelength_nm, t_ns, fp, ip, row, kernel._times, kernel._xs, x)
                except TypeError:  # not an array of a type compiled at load
                    copy_first = True
            if r == 1:
                if np.ndim(wavelength_nm) != 1:
                    r = -2
                else:
                    w[:] = wavelength_nm
                    r = step(w, int(t_ns), fp, ip, row, kernel._times, kernel._xs, x)
            if r == -2:
                raise DatasetError(f"feature kernel expects {c} channels, got shape {np.shape(wavelength_nm)}")
            if r:
                kernel._grow()
                update(wavelength_nm, t_ns)

        return update

    def reset(self) -> None:
        """Forget every sample: the next valid one starts a segment."""
        self._ip[_N : _REFS + self._n_lags] = 0

    def _grow(self) -> None:
        # rare (a lag spanning more samples than the buffer holds): double it,
        # keeping every sample from the oldest reference on at its index mod cap
        old_cap = self._times.shape[0]
        n = int(self._ip[_N])
        first = int(self._ip[_REFS : _REFS + self._n_lags].min())
        cap = 2 * old_cap
        times, xs = np.zeros(cap, dtype=np.int64), np.zeros((cap, self._xs.shape[1]))
        idx = np.arange(first, n)
        times[idx % cap] = self._times[idx % old_cap]
        xs[idx % cap] = self._xs[idx % old_cap]
        self._times, self._xs = times, xs
