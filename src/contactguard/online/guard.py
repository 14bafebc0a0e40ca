"""Per-sample checks of the wavelengths before they are scored (docs/online.md, *Faults*).

A sample is admitted, with its lost peaks (NaN) held at the channel's last
valid value, or dropped:

* **lost**: a channel's peak is lost (NaN) and either it has been lost for
  more than ``fill_nan_max_samples`` samples in a row or it has no valid value
  yet to hold. This is ingest's rule (``source.fill_nan_max_samples``,
  :func:`contactguard.recordings.tables.fill_short_nan_runs`), applied as the
  samples come: the first ``fill_nan_max_samples`` of a longer run are held
  (the runner cannot know the run will be long), the rest dropped.
* **implausible**: a value outside the channel's plausible range (the range
  the training data saw, widened by ``runner.plausibility.margin_nm``), or
  infinite. Without a range (a model trained before it was recorded) only
  infinite values are implausible.

One numba call per sample, a few comparisons per channel, nothing allocated.
A dropped sample leaves the held values as they were.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from contactguard.errors import ModelError

OK = 0
LOST = 1
IMPLAUSIBLE = 2

# the largest finite float64: "no range" still refuses +-inf
_NO_LIMIT = np.finfo(np.float64).max


@njit(cache=True, nogil=True)
def _admit(values, lo, hi, held, nan_run, max_run):  # type: ignore[no-untyped-def]  # noqa: ANN001, ANN202
    n = values.shape[0]
    for i in range(n):
        v = values[i]
        if v != v:  # a lost peak: held if a value is there to hold and the run is short
            if nan_run[i] >= max_run or held[i] != held[i]:
                return 1
        elif not (lo[i] <= v <= hi[i]):
            return 2
    for i in range(n):
        v = values[i]
        if v != v:
            nan_run[i] += 1
        else:
            held[i] = v
            nan_run[i] = 0
    return 0


class SampleGuard:
    """Holds lost peaks and refuses implausible values, channel by channel.

    ``range_nm``: ``(min, max)`` per channel (nm, shape (C,) each) or None.
    After :meth:`admit` returns :data:`OK`, :attr:`sample` (float64, shape
    (C,)) holds the values to score.
    """

    def __init__(self, n_channels: int, range_nm: tuple[np.ndarray, np.ndarray] | None, fill_nan_max_samples: int) -> None:
        if range_nm is None:
            self.lo = np.full(n_channels, -_NO_LIMIT)
            self.hi = np.full(n_channels, _NO_LIMIT)
        else:
            self.lo = np.ascontiguousarray(range_nm[0], dtype=np.float64)
            self.hi = np.ascontiguousarray(range_nm[1], dtype=np.float64)
        self.checks_range = range_nm is not None
        self.max_run = int(fill_nan_max_samples)
        self.sample = np.full(n_channels, np.nan)
        self._nan_run = np.zeros(n_channels, dtype=np.int64)
        # compiled (or read from numba's cache) now, for both packet value types, never on the first sample
        for dtype in (np.float32, np.float64):
            _admit(np.full(n_channels, np.nan, dtype=dtype), self.lo, self.hi, self.sample, self._nan_run, self.max_run)
        self.reset()

    def admit(self, values: np.ndarray) -> int:
        """:data:`OK`, :data:`LOST` or :data:`IMPLAUSIBLE` for one sample (shape (C,), nm)."""
        return _admit(values, self.lo, self.hi, self.sample, self._nan_run, self.max_run)  # type: ignore[no-any-return]

    def reset(self) -> None:
        """Forget the held values: nothing is held across a reset."""
        self.sample[:] = np.nan
        self._nan_run[:] = 0


def plausible_range(wavelength_range_nm: object, channel_names: list[str], margin_nm: float, where: str) -> tuple[np.ndarray, np.ndarray] | None:
    """The model metadata's ``wavelength_range_nm`` (``{"min": [...], "max": [...]}``,
    one value per channel) widened by ``margin_nm``; None when the model has none."""
    if wavelength_range_nm is None:
        return None
    try:
        lo = np.asarray(wavelength_range_nm["min"], dtype=np.float64)  # type: ignore[index]
        hi = np.asarray(wavelength_range_nm["max"], dtype=np.float64)  # type: ignore[index]
    except (KeyError, TypeError, ValueError):
        lo = hi = np.empty(0)
    n = len(channel_names)
    if lo.shape != (n,) or hi.shape != (n,) or not (np.isfinite(lo).all() and np.isfinite(hi).all() and (lo <= hi).all()):
        raise ModelError(
            f"model {where}: wavelength_range_nm {wavelength_range_nm!r} is not a finite min <= max per channel "
            f"for its {n} channels; re-train it (dvc repro) or use another model"
        )
    return lo - margin_nm, hi + margin_nm
