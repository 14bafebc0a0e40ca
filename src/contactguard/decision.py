"""From collision probability to an on/off collision state.

One implementation serves evaluation (whole arrays, :func:`apply_hysteresis`)
and the online runner (one sample at a time, :meth:`Hysteresis.step`), so the
latencies reported offline are the ones the operator hears.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from contactguard.errors import ConfigError


@dataclass(frozen=True)
class Thresholds:
    """Switch on at ``on``, off at ``off``; a state is held at least ``min_hold_s``."""

    on: float = 0.6
    off: float = 0.4
    min_hold_s: float = 0.25

    def __post_init__(self) -> None:
        if not (0.0 <= self.off <= self.on <= 1.0):
            raise ConfigError(f"thresholds: need 0 <= off <= on <= 1 (got on={self.on}, off={self.off})")
        if self.min_hold_s < 0:
            raise ConfigError(f"thresholds: min_hold_s must be >= 0 (got {self.min_hold_s})")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, float]) -> Thresholds:
        return cls(on=float(d["on"]), off=float(d["off"]), min_hold_s=float(d["min_hold_s"]))


class Hysteresis:
    """Stateful on/off decision. ``step`` is cheap: no allocation, no validation.

    ``t_ns`` is whatever clock the hold time is measured on: evaluation steps
    it on a recording's device time; the online runner on its own monotonic
    clock (``time.monotonic_ns``), so that no device clock can freeze it.
    """

    __slots__ = ("_on", "_off", "_hold_ns", "state", "_since_ns")

    def __init__(self, thresholds: Thresholds) -> None:
        self._on = thresholds.on
        self._off = thresholds.off
        self._hold_ns = int(thresholds.min_hold_s * 1e9)
        self.state = False
        self._since_ns: int | None = None

    def reset(self) -> None:
        self.state = False
        self._since_ns = None

    def step(self, p: float, t_ns: int) -> bool:
        """Feed one probability at time ``t_ns``; return the state after it.

        A NaN probability never switches the state.
        """
        if self._since_ns is None:
            self._since_ns = t_ns
        if t_ns - self._since_ns >= self._hold_ns:
            if not self.state and p >= self._on:
                self.state = True
                self._since_ns = t_ns
            elif self.state and p <= self._off:
                self.state = False
                self._since_ns = t_ns
        return self.state


def apply_hysteresis(p: np.ndarray, t_ns: np.ndarray, thresholds: Thresholds) -> np.ndarray:
    """The state after each sample of one continuous stream (int8 array, shape (n,))."""
    h = Hysteresis(thresholds)
    out = np.empty(len(p), dtype=np.int8)
    for i, (pi, ti) in enumerate(zip(p.tolist(), t_ns.tolist(), strict=True)):
        out[i] = h.step(pi, ti)
    return out


def choose_thresholds(
    y_true: np.ndarray,
    p: np.ndarray,
    gap: float = 0.2,
    min_hold_s: float = 0.25,
    prefer_on: float = 0.6,
    j_tolerance: float = 0.01,
) -> Thresholds:
    """Pick ``on`` from a validation ROC, ``off`` = ``on - gap``.

    Youden's J (TPR - FPR) is flat near its top: on the default dataset every
    threshold from about 0.3 to 0.9 is within 0.01 of the best, and its
    argmax alone landed anywhere from 0.3 to 0.8 between libraries and runs.
    So every threshold whose J lies within ``j_tolerance`` of the best counts
    as equally good, and ``on`` is ``prefer_on`` (the runner's documented
    default) when it is one of them, else the good threshold nearest to it.
    ``j_tolerance=0`` gives the plain argmax.

    ``on`` is kept within [0.3, 0.9] so that one lucky split cannot make the
    detector trigger-happy or deaf; ``off`` at least 0.05.
    """
    from sklearn.metrics import roc_curve

    y = np.asarray(y_true).astype(int)
    if y.min() == y.max():
        return Thresholds(min_hold_s=min_hold_s)
    score = np.asarray(p, dtype=float)
    fpr, tpr, thr = roc_curve(y, score)
    j = tpr - fpr
    finite = np.isfinite(thr)
    thr, j = thr[finite], j[finite]
    best = float(np.max(j))
    good = thr[j >= best - j_tolerance]
    pos, neg = y == 1, y == 0
    j_prefer = float(np.mean(score[pos] >= prefer_on) - np.mean(score[neg] >= prefer_on))
    chosen = prefer_on if j_prefer >= best - j_tolerance else float(good[np.argmin(np.abs(good - prefer_on))])
    on = float(np.clip(chosen, 0.3, 0.9))
    off = float(max(0.05, on - gap))
    return Thresholds(on=round(on, 4), off=round(off, 4), min_hold_s=min_hold_s)
