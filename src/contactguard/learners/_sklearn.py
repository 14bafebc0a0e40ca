"""What sklearn's two boosters share: skops files, the estimator as the native
model, and skl2onnx export."""

from __future__ import annotations

from pathlib import Path
from typing import Any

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

    def _to_onnx(self, n_features: int) -> Any:
        from contactguard.learners.onnx_export import sklearn_to_onnx

        return sklearn_to_onnx(self._model, n_features)
