"""XGBoost (``hist`` trees), trained with its native API, saved as UBJ.

Knob mapping: ``n_estimators`` -> boosting rounds; ``max_depth``;
``learning_rate`` -> ``eta``; ``max_features`` "log2" -> ``colsample_bynode``
(per-split column sampling, as sklearn's ``max_features``); ``subsample`` ->
``subsample`` (row sampling per tree).
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from contactguard.errors import ModelError
from contactguard.learners._booster import BoosterLearner
from contactguard.learners.base import feature_fraction, sigmoid


class Xgboost(BoosterLearner):
    library = "xgboost"
    native_file = "model.ubj"

    def native_params(self, n_features: int) -> dict[str, Any]:
        k = self.knobs
        return {
            "objective": "binary:logistic",
            "tree_method": "hist",
            "max_depth": k.max_depth,
            "eta": k.learning_rate,
            "colsample_bynode": feature_fraction(k.max_features, n_features),
            "subsample": k.subsample,
            "seed": self.seed,
            "nthread": self.n_threads,
            "verbosity": 0,
        }

    def _fit(self, X: np.ndarray, y: np.ndarray) -> None:
        import xgboost as xgb

        dtrain = xgb.DMatrix(X, label=y, nthread=self.n_threads)
        self._booster = xgb.train(self.native_params(X.shape[1]), dtrain, num_boost_round=self.knobs.n_estimators)

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        return self._booster.inplace_predict(X)

    def _base_margin(self) -> float:
        cfg = json.loads(self._booster.save_config())
        text = str(cfg["learner"]["learner_model_param"]["base_score"]).strip("[]")
        base_score = float(text)
        return float(np.log(base_score / (1.0 - base_score)))

    def _staged_predict_proba(self, X: np.ndarray) -> Iterator[np.ndarray]:
        # One tree at a time (its margin less the base margin), summed: linear
        # in the number of trees, where predicting with iteration_range=(0, i)
        # for every i would be quadratic.
        base = self._base_margin()
        margin = np.full(len(X), base, dtype=np.float64)
        for i in range(self._booster.num_boosted_rounds()):
            tree = self._booster.inplace_predict(X, iteration_range=(i, i + 1), predict_type="margin")
            margin += np.asarray(tree, dtype=np.float64) - base
            yield sigmoid(margin)

    @classmethod
    def _load(cls, path: Path) -> tuple[Any, int]:
        import xgboost as xgb

        try:
            booster = xgb.Booster(model_file=str(path))
        except xgb.core.XGBoostError as err:
            raise ModelError(f"{path}: not a readable XGBoost model ({str(err).splitlines()[0]}); retrain it") from None
        return booster, int(booster.num_features())

    def _set_native(self, model: Any, n_features: int) -> None:
        model.set_param({"nthread": self.n_threads})
        super()._set_native(model, n_features)

    def log_mlflow(self, model_dir: Path, X_example: np.ndarray) -> None:
        import mlflow
        from mlflow.models import infer_signature

        mlflow.xgboost.log_model(
            self.native_model,
            name="model",
            model_format="ubj",
            signature=infer_signature(X_example, self.predict_proba(X_example)),
            input_example=X_example,
            pip_requirements=[f"xgboost=={__import__('xgboost').__version__}"],
        )

    def _to_onnx(self, n_features: int) -> Any:
        import onnxmltools
        from onnxmltools.convert.common.data_types import FloatTensorType

        return onnxmltools.convert_xgboost(self._booster, initial_types=[("input", FloatTensorType([None, n_features]))])
