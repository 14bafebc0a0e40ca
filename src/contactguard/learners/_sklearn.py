"""What sklearn's two boosters share: skops files, the estimator as the native
model, and skl2onnx export."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from contactguard.learners import _skops
from contactguard.learners.base import Learner


class SklearnLearner(Learner):
    """A learner whose fitted sklearn estimator is ``self._model``."""

    _model: Any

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

    def log_mlflow(self, model_dir: Path, X_example: np.ndarray) -> None:
        import importlib.metadata as md

        import mlflow
        from mlflow.models import infer_signature

        mlflow.sklearn.log_model(
            self.native_model,
            name="model",
            serialization_format="skops",
            skops_trusted_types=_skops.trusted_types(model_dir / self.native_file),
            signature=infer_signature(X_example, self.native_model.predict_proba(X_example)),
            input_example=X_example,
            pyfunc_predict_fn="predict_proba",
            pip_requirements=[f"scikit-learn=={md.version('scikit-learn')}", f"skops=={md.version('skops')}"],
        )

    def _to_onnx(self, n_features: int) -> Any:
        from contactguard.learners.onnx_export import sklearn_to_onnx

        return sklearn_to_onnx(self._model, n_features)
