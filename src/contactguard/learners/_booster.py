"""What XGBoost and LightGBM share: a native ``Booster`` kept as ``self._booster``,
saved with its own ``save_model``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from contactguard.learners.base import Learner


class BoosterLearner(Learner):
    """A learner whose fitted model is the library's ``Booster``, ``self._booster``."""

    _booster: Any = None

    def _save(self, path: Path) -> None:
        self._booster.save_model(str(path))

    def _set_native(self, model: Any, n_features: int) -> None:
        self._booster, self.n_features = model, n_features

    @property
    def native_model(self) -> Any:
        return self._booster
