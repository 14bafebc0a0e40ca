"""sklearn's GradientBoostingClassifier: the paper's learner (one core)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from contactguard.learners import _skops
from contactguard.learners.base import Learner


class SklearnGbm(Learner):
    library = "sklearn_gbm"
    native_file = "model.skops"

    _model: Any = None

    def native_params(self, n_features: int) -> dict[str, Any]:
        k = self.knobs
        return {
            "n_estimators": k.n_estimators,
            "max_depth": k.max_depth,
            "learning_rate": k.learning_rate,
            "max_features": None if k.max_features == "all" else "log2",
            "subsample": k.subsample,
            "random_state": self.seed,
        }

    def _fit(self, X: np.ndarray, y: np.ndarray) -> None:
        from sklearn.ensemble import GradientBoostingClassifier

        self._model = GradientBoostingClassifier(**self.native_params(X.shape[1])).fit(X, y)

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        return self._model.predict_proba(X)[:, 1]

    def _staged_predict_proba(self, X: np.ndarray) -> Iterator[np.ndarray]:
        for p in self._model.staged_predict_proba(X):
            yield p[:, 1]

    def _save(self, path: Path) -> None:
        _skops.dump(self._model, path)

    @classmethod
    def _load(cls, path: Path) -> tuple[Any, int]:
        model = _skops.load(path)
        return model, int(model.n_features_in_)

    def _set_native(self, model: Any, n_features: int) -> None:
        self._model, self.n_features = model, n_features

    @property
    def native_model(self) -> Any:
        return self._model

    def _to_onnx(self, n_features: int) -> Any:
        from contactguard.learners.onnx_export import sklearn_to_onnx

        return sklearn_to_onnx(self._model, n_features)
