"""sklearn's HistGradientBoostingClassifier (binned, OpenMP threads).

Knob mapping: ``n_estimators`` -> ``max_iter``; ``max_depth`` as given with
``max_leaf_nodes = 2**max_depth`` (depth-wise trees as in sklearn's GBM);
``max_features`` "log2" -> the per-split feature fraction; ``subsample`` ->
none: HistGradientBoostingClassifier has no row bagging, so configurations
that differ only in ``subsample`` are the same model here (the report says
so). Early stopping is off so that every configuration runs its iterations.

``l2_regularization = 1`` (XGBoost's default ``lambda``; sklearn's default
is 0): without it a leaf whose samples the model already classifies with
near certainty has a hessian near zero, and its Newton step -G/H explodes.
Measured on the default offline data (500 iterations, depth 3, lr 0.2,
shuffled 4-fold): raw scores up to 8e5 and 99.38 % ± 0.22 with all
features, 92.1 % ± 12.9 with log2; with it, 99.54 % ± 0.04
and 99.54 % ± 0.03, raw scores within ±23.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from contactguard.learners._sklearn import SklearnLearner
from contactguard.learners.base import feature_fraction


L2_REGULARIZATION = 1.0


class SklearnHist(SklearnLearner):
    library = "sklearn_hist"
    native_file = "model.skops"

    _model: Any = None

    def native_params(self, n_features: int) -> dict[str, Any]:
        k = self.knobs
        return {
            "max_iter": k.n_estimators,
            "max_depth": k.max_depth,
            "max_leaf_nodes": 2**k.max_depth,
            "learning_rate": k.learning_rate,
            "max_features": feature_fraction(k.max_features, n_features),
            "early_stopping": False,
            "l2_regularization": L2_REGULARIZATION,
            "random_state": self.seed,
        }

    def _threads(self) -> Any:
        from threadpoolctl import threadpool_limits

        return threadpool_limits(limits=self.n_threads, user_api="openmp")

    def _fit(self, X: np.ndarray, y: np.ndarray) -> None:
        from sklearn.ensemble import HistGradientBoostingClassifier

        with self._threads():
            self._model = HistGradientBoostingClassifier(**self.native_params(X.shape[1])).fit(X, y)

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        with self._threads():
            return self._model.predict_proba(X)[:, 1]

    def _staged_predict_proba(self, X: np.ndarray) -> Iterator[np.ndarray]:
        with self._threads():
            stages = [p[:, 1] for p in self._model.staged_predict_proba(X)]
        yield from stages
