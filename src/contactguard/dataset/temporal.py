"""Causal temporal features: how each base feature changed over the last lags.

For a lag ``L`` (ns) and a sample at device time ``t``, the feature is
``x(t) - x(ref)``, with ``ref`` the latest *valid* sample at or before
``t - L`` in the same segment, or the segment's first sample when none is that
old (so the first samples of a stream get 0, not a gap in the features).

- **Time, not counts.** Everything is on ``t_ns``, so a 1 kHz stream and a
  100 Hz recording mean the same lag.
- **Valid samples.** A sample is valid when the sum of squares of its base
  features is finite (all finite; features are ppm or unit-free, far below
  the 1e154 where the square would overflow); one dot product online.
  An invalid sample (a lost peak: NaN) gets NaN for every temporal feature and
  is never a reference nor the end of a segment. The online sources drop such
  samples before the detector; the batch function skips them the same way, so
  both give the same numbers on the valid samples whether or not the invalid
  ones were kept.
- **Segments.** A segment restarts at a valid sample that comes more than
  ``max_gap_ns`` after the previous valid one, or before it (the clock went
  back: a new stream). A dropped sample shorter than the gap keeps it.

:func:`temporal_deltas` is the batch form (one session, vectorised with
``np.searchsorted``); :class:`TemporalWindow` is the online form, a ring
buffer updated per sample without allocating. Both compute each delta as the
same float64 subtraction of the same two stored values, so given the same
base features they agree bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from contactguard.errors import DatasetError


def temporal_deltas(t_ns: np.ndarray, base: np.ndarray, lags_ns: Sequence[int], max_gap_ns: int) -> np.ndarray:
    """``(n, len(lags_ns) * B)`` float64: per lag (in order), ``base - base[ref]``.

    ``t_ns``: (n,) int64 device times in stream order; ``base``: (n, B) float64.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    x = np.asarray(base, dtype=np.float64)
    if x.ndim != 2 or t.shape != (x.shape[0],):
        raise DatasetError(f"temporal features need (n,) times and (n, B) base features, got {t.shape} and {x.shape}")
    n, b = x.shape
    out = np.full((n, len(lags_ns) * b), np.nan)
    rows = np.flatnonzero(np.isfinite(np.einsum("ij,ij->i", x, x)))
    if rows.size == 0:
        return out
    tv, xv = t[rows], x[rows]
    dt = np.diff(tv)
    new = np.concatenate([[True], (dt > max_gap_ns) | (dt < 0)])
    start = np.maximum.accumulate(np.where(new, np.arange(rows.size), 0))
    # a key that increases over the whole stream, equal to t within a segment up
    # to a constant: one searchsorted finds every reference, clipped to the segment
    step = np.where(new[1:], 1, dt)
    key = np.concatenate([[0], np.cumsum(step)])
    for k, lag in enumerate(lags_ns):
        ref = np.maximum(np.searchsorted(key, key - int(lag), side="right") - 1, start)
        out[rows, k * b : (k + 1) * b] = xv - xv[ref]
    return out


class TemporalWindow:
    """The online form of :func:`temporal_deltas`: the last samples' times and
    base features in a ring buffer, one :meth:`update` per sample.

    ``out``: the (len(lags_ns) * B,) float64 array the deltas are written to
    (a view into the detector's feature row). The buffer starts with room for
    ``capacity`` samples and doubles, rarely, when a lag spans more.
    """

    def __init__(self, n_base: int, lags_ns: Sequence[int], max_gap_ns: int, out: np.ndarray, capacity: int = 256) -> None:
        self.n_base = int(n_base)
        self.lags_ns = tuple(int(v) for v in lags_ns)
        self.max_gap_ns = int(max_gap_ns)
        if out.shape != (len(self.lags_ns) * self.n_base,) or out.dtype != np.float64:
            raise DatasetError(f"temporal window: out must be float64 of shape ({len(self.lags_ns) * self.n_base},), got {out.dtype} {out.shape}")
        self.out = out
        self._views = [out[k * self.n_base : (k + 1) * self.n_base] for k in range(len(self.lags_ns))]
        self._cap = int(capacity)
        self._t = [0] * self._cap
        self._x = np.zeros((self._cap, self.n_base))
        self._rows = list(self._x)  # row views: a slot is a list lookup, not a new view
        self.reset()

    def reset(self) -> None:
        """Forget every sample: the next valid one starts a segment."""
        self._n = 0  # valid samples stored since the segment started
        self._refs = [0] * len(self.lags_ns)
        self._last_t = 0

    def update(self, t_ns: int, base: np.ndarray) -> None:
        """Take the sample (``t_ns``, ``base`` (B,) float64) and write its deltas to ``out``."""
        if not math.isfinite(base.dot(base)):
            self.out[:] = np.nan
            return
        n = self._n
        if n and (t_ns - self._last_t > self.max_gap_ns or t_ns < self._last_t):
            self.reset()
            n = 0
        refs = self._refs
        if n - min(refs) >= self._cap:
            self._grow()
        cap, times, xs = self._cap, self._t, self._rows
        slot = n % cap
        times[slot] = t_ns
        now = xs[slot]
        now[:] = base
        n += 1
        self._n = n
        self._last_t = t_ns
        for k, lag in enumerate(self.lags_ns):
            r = refs[k]
            target = t_ns - lag
            while r + 1 < n and times[(r + 1) % cap] <= target:
                r += 1
            refs[k] = r
            np.subtract(now, xs[r % cap], out=self._views[k])

    def _grow(self) -> None:
        old_cap, first, n = self._cap, min(self._refs), self._n
        cap = 2 * old_cap
        times, xs = [0] * cap, np.zeros((cap, self.n_base))
        for i in range(first, n):
            times[i % cap] = self._t[i % old_cap]
            xs[i % cap] = self._x[i % old_cap]
        self._cap, self._t, self._x, self._rows = cap, times, xs, list(xs)
