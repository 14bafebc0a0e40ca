"""LightGBM, trained with its native API, saved as its text model.

Knob mapping: ``n_estimators`` -> boosting rounds; ``max_depth`` with
``num_leaves = 2**max_depth`` (depth-wise trees as in sklearn's GBM);
``learning_rate``; ``max_features`` "log2" -> ``feature_fraction_bynode``
(per-split column sampling); ``subsample`` -> ``bagging_fraction`` with
``bagging_freq = 1`` (bagging is off without a frequency). ``deterministic``
and ``force_col_wise`` make reruns give the same trees.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from contactguard.errors import ModelError
from contactguard.learners._booster import BoosterLearner
from contactguard.learners.base import feature_fraction, sigmoid


class Lightgbm(BoosterLearner):
    library = "lightgbm"
    native_file = "model.txt"

    def native_params(self, n_features: int) -> dict[str, Any]:
        k = self.knobs
        params: dict[str, Any] = {
            "objective": "binary",
            "max_depth": k.max_depth,
            "num_leaves": 2**k.max_depth,
            "learning_rate": k.learning_rate,
            "feature_fraction_bynode": feature_fraction(k.max_features, n_features),
            "bagging_fraction": k.subsample,
            "bagging_freq": 1 if k.subsample < 1 else 0,
            "seed": self.seed,
            "num_threads": self.n_threads,
            # XGBoost's min_child_weight default: without it a leaf of
            # saturated rows gets a huge Newton step (|value| ~ 1e4 at
            # learning rate 0.6 with bagging), which float32 ONNX cannot sum
            # to 1e-5.
            "min_sum_hessian_in_leaf": 1.0,
            "deterministic": True,
            "force_col_wise": True,
            "verbose": -1,
        }
        return params

    def _fit(self, X: np.ndarray, y: np.ndarray) -> None:
        import lightgbm as lgb

        params = self.native_params(X.shape[1])
        dtrain = lgb.Dataset(X, label=y, params={"verbose": -1}, free_raw_data=True)
        self._booster = lgb.train(params, dtrain, num_boost_round=self.knobs.n_estimators)

    def _predict_proba(self, X: np.ndarray) -> np.ndarray:
        return self._booster.predict(X, num_threads=self.n_threads)

    def _staged_predict_proba(self, X: np.ndarray) -> Iterator[np.ndarray]:
        # Tree i's raw score alone, summed (the first tree carries the initial
        # score): linear in the number of trees.
        margin = np.zeros(len(X), dtype=np.float64)
        n_trees = self._booster.num_trees()
        for i in range(n_trees):
            margin += self._booster.predict(X, start_iteration=i, num_iteration=1, raw_score=True, num_threads=self.n_threads)
            yield sigmoid(margin)
        # LightGBM stops adding trees once no leaf can be split (the training
        # rows are fitted); the model after those iterations is the last one
        for _ in range(n_trees, self.knobs.n_estimators):
            yield sigmoid(margin)

    @classmethod
    def _load(cls, path: Path) -> tuple[Any, int]:
        import lightgbm as lgb

        try:
            booster = lgb.Booster(model_file=str(path))
        except lgb.basic.LightGBMError as err:
            raise ModelError(f"{path}: not a readable LightGBM model ({err}); retrain it") from None
        return booster, int(booster.num_feature())

    def _float32_thresholds(self) -> Any:
        """The same booster with every split threshold floored to float32
        (:func:`~contactguard.learners.onnx_export.floor_to_float32`), which
        the ONNX converter then stores exactly."""
        import lightgbm as lgb

        from contactguard.learners.onnx_export import floor_to_float32

        # tree_sizes holds each tree's byte length, which the new numbers
        # change; without it LightGBM reads the trees one after another
        lines = [ln for ln in self._booster.model_to_string().split("\n") if not ln.startswith("tree_sizes=")]
        for i, line in enumerate(lines):
            if line.startswith("threshold="):
                values = line.removeprefix("threshold=").split(" ")
                lines[i] = "threshold=" + " ".join(repr(floor_to_float32(float(v))) for v in values if v)
        return lgb.Booster(model_str="\n".join(lines))

    def log_mlflow(self, model_dir: Path, X_example: np.ndarray) -> None:
        import mlflow
        from mlflow.models import infer_signature

        mlflow.lightgbm.log_model(
            self.native_model,
            name="model",
            signature=infer_signature(X_example, self.predict_proba(X_example)),
            input_example=X_example,
            pip_requirements=[f"lightgbm=={__import__('lightgbm').__version__}"],
        )

    def _to_onnx(self, n_features: int) -> Any:
        import onnxmltools
        from onnxmltools.convert.common.data_types import FloatTensorType

        return onnxmltools.convert_lightgbm(
            self._float32_thresholds(), initial_types=[("input", FloatTensorType([None, n_features]))], zipmap=False
        )
