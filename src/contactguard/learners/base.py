"""The one interface every learning library sits behind.

A :class:`Learner` is built from the paper's knobs (:class:`Knobs`), a seed and
a thread count; it fits on a float32 feature matrix, predicts the collision
probability, yields staged predictions (one per boosting iteration, for
learning curves), saves itself in the library's native format and exports
itself to ONNX.

Features are float32 everywhere: the ONNX model takes one float32 input, so
the native model is fitted and queried on the same float32 values, which is
what makes the two agree to 1e-5.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from contactguard.errors import ModelError

MaxFeatures = Literal["all", "log2"]


@dataclass(frozen=True)
class Knobs:
    """The paper's hyper-parameters, library-neutral.

    ``max_features`` "log2" means ``max(1, int(log2(F)))`` of the F features are
    drawn at each split (sklearn's meaning); ``subsample`` is the fraction of
    rows each tree sees (stochastic gradient boosting).
    """

    n_estimators: int = 100
    max_depth: int = 3
    learning_rate: float = 0.1
    max_features: MaxFeatures = "all"
    subsample: float = 1.0

    def __post_init__(self) -> None:
        if self.n_estimators < 1:
            raise ModelError(f"n_estimators must be >= 1 (got {self.n_estimators})")
        if self.max_depth < 1:
            raise ModelError(f"max_depth must be >= 1 (got {self.max_depth})")
        if not self.learning_rate > 0:
            raise ModelError(f"learning_rate must be > 0 (got {self.learning_rate})")
        if self.max_features not in ("all", "log2"):
            raise ModelError(f"max_features must be 'all' or 'log2' (got {self.max_features!r})")
        if not 0 < self.subsample <= 1:
            raise ModelError(f"subsample must be in (0, 1] (got {self.subsample})")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Knobs:
        try:
            return cls(
                n_estimators=int(d["n_estimators"]),
                max_depth=int(d["max_depth"]),
                learning_rate=float(d["learning_rate"]),
                max_features=d["max_features"],
                subsample=float(d["subsample"]),
            )
        except KeyError as err:
            raise ModelError(f"model params: missing {err.args[0]!r} (expected {', '.join(cls.__dataclass_fields__)})") from None

    def replace(self, **changes: Any) -> Knobs:
        return Knobs.from_dict(self.to_dict() | changes)

    def label(self) -> str:
        return (
            f"n{self.n_estimators}_d{self.max_depth}_lr{self.learning_rate:g}"
            f"_mf{self.max_features}_ss{self.subsample:g}"
        )


def features_per_split(max_features: MaxFeatures, n_features: int) -> int:
    """How many features a split may look at (sklearn's rule for "log2")."""
    if max_features == "all":
        return n_features
    return max(1, int(math.log2(n_features)))


def feature_fraction(max_features: MaxFeatures, n_features: int) -> float:
    """The per-split column fraction that makes floor- and round-based libraries
    (sklearn hist floors, XGBoost and LightGBM round) all draw
    :func:`features_per_split` columns: k + 0.25 of F."""
    k = features_per_split(max_features, n_features)
    if k == n_features:
        return 1.0
    return (k + 0.25) / n_features


def as_features(X: Any) -> np.ndarray:
    """A C-contiguous float32 matrix (n, F)."""
    arr = np.ascontiguousarray(np.asarray(X, dtype=np.float32))
    if arr.ndim != 2:
        raise ModelError(f"features: expected a 2-D array (n, F), got shape {arr.shape}")
    return arr


def as_labels(y: Any) -> np.ndarray:
    arr = np.asarray(y).astype(np.int32).ravel()
    bad = set(np.unique(arr).tolist()) - {0, 1}
    if bad:
        raise ModelError(f"labels: expected 0/1, found {sorted(bad)[:5]}")
    return arr


def sigmoid(margin: np.ndarray) -> np.ndarray:
    from scipy.special import expit

    return np.asarray(expit(np.asarray(margin, dtype=np.float64)), dtype=np.float64)


class Learner(ABC):
    """A gradient-boosting classifier of one library behind one interface."""

    library: ClassVar[str]
    native_file: ClassVar[str]  # file name inside the model folder

    def __init__(self, knobs: Knobs, seed: int = 0, n_threads: int = 1) -> None:
        self.knobs = knobs
        self.seed = int(seed)
        self.n_threads = int(n_threads)
        self.n_features: int | None = None

    # -- the library's own parameters -------------------------------------
    @abstractmethod
    def native_params(self, n_features: int) -> dict[str, Any]:
        """The knobs, seed and threads in the library's own vocabulary."""

    # -- fitting and prediction --------------------------------------------
    @abstractmethod
    def _fit(self, X: np.ndarray, y: np.ndarray) -> None: ...

    @abstractmethod
    def _predict_proba(self, X: np.ndarray) -> np.ndarray: ...

    @abstractmethod
    def _staged_predict_proba(self, X: np.ndarray) -> Iterator[np.ndarray]: ...

    def fit(self, X: Any, y: Any) -> Learner:
        Xf = as_features(X)
        yi = as_labels(y)
        if len(Xf) != len(yi):
            raise ModelError(f"{self.library}: {len(Xf)} feature rows but {len(yi)} labels")
        if len(np.unique(yi)) < 2:
            raise ModelError(f"{self.library}: the training data holds one class only; need collisions and free motion")
        self.n_features = Xf.shape[1]
        self._fit(Xf, yi)
        return self

    def _check_fitted(self, X: np.ndarray) -> None:
        if self.n_features is None:
            raise ModelError(f"{self.library}: the model is not fitted; call fit() or load() first")
        if X.shape[1] != self.n_features:
            raise ModelError(f"{self.library}: the model takes {self.n_features} features, got {X.shape[1]}")

    def predict_proba(self, X: Any) -> np.ndarray:
        """Collision probability per row, float64 shape (n,)."""
        Xf = as_features(X)
        self._check_fitted(Xf)
        return np.asarray(self._predict_proba(Xf), dtype=np.float64).ravel()

    def staged_predict_proba(self, X: Any) -> Iterator[np.ndarray]:
        """Collision probability (n,) after each boosting iteration, in order."""
        Xf = as_features(X)
        self._check_fitted(Xf)
        for p in self._staged_predict_proba(Xf):
            yield np.asarray(p, dtype=np.float64).ravel()

    # -- persistence ---------------------------------------------------------
    @abstractmethod
    def _save(self, path: Path) -> None: ...

    @classmethod
    @abstractmethod
    def _load(cls, path: Path) -> tuple[Any, int]:
        """Read the native file; return (native model, n_features)."""

    def save(self, directory: str | Path) -> Path:
        """Write the native model file into ``directory``; return its path."""
        if self.n_features is None:
            raise ModelError(f"{self.library}: nothing to save; fit the model first")
        path = Path(directory) / self.native_file
        path.parent.mkdir(parents=True, exist_ok=True)
        self._save(path)
        return path

    @classmethod
    def load(cls, path: str | Path, knobs: Knobs | None = None, n_threads: int = 1) -> Learner:
        p = Path(path)
        if not p.exists():
            raise ModelError(f"{p}: no {cls.library} model file; run 'contactguard stage train --library {cls.library}'")
        learner = cls(knobs or Knobs(), n_threads=n_threads)
        learner._set_native(*cls._load(p))
        return learner

    @abstractmethod
    def _set_native(self, model: Any, n_features: int) -> None: ...

    @property
    @abstractmethod
    def native_model(self) -> Any:
        """The library's own fitted object (for MLflow's flavours and ONNX)."""

    # -- MLflow --------------------------------------------------------------
    @abstractmethod
    def log_mlflow(self, model_dir: Path, X_example: np.ndarray) -> None:
        """Log the native model in the active MLflow run through the library's own
        flavour (no pickle), as ``model``, with a signature and ``X_example`` as
        input example; ``model_dir`` holds the saved native file."""

    # -- ONNX ----------------------------------------------------------------
    @abstractmethod
    def _to_onnx(self, n_features: int) -> Any: ...

    def to_onnx(self) -> Any:
        """An ``onnx.ModelProto`` with one float32 input "input" [N, F] and the
        outputs "label" int64 [N] and "probabilities" float32 [N, 2]."""
        from contactguard.learners.onnx_export import normalise

        if self.n_features is None:
            raise ModelError(f"{self.library}: nothing to export; fit the model first")
        return normalise(self._to_onnx(self.n_features), self.library)
