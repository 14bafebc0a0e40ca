"""sklearn's GradientBoostingClassifier: the paper's learner (one core)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from contactguard.learners._sklearn import SklearnLearner


class SklearnGbm(SklearnLearner):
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
