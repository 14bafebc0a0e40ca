"""Learning libraries behind one interface, and loading a trained model folder.

``get_learner(library)`` gives the :class:`~contactguard.learners.base.Learner`
class of a library; ``load_model(model_dir)`` reads ``models/<library>/``
(metadata.json and the native file) and gives an object with
``predict_proba(X) -> (n,)`` and ``metadata``.
"""

from __future__ import annotations

import importlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from contactguard.errors import ModelError

# OpenMP threads (sklearn hist, XGBoost, LightGBM) spin while they wait by
# default; on a machine whose cores are shared with other jobs that made small
# fits with 2 threads 5 to 10 times slower than with 1 (measured on 2 cores).
# Passive waiting costs little when the machine is idle. It only takes effect
# when set before the OpenMP runtime starts, so here, at import; a value the
# user set wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from contactguard.learners.base import Knobs, Learner  # noqa: E402

_MODULES = {
    "sklearn_gbm": ("contactguard.learners.sklearn_gbm", "SklearnGbm"),
    "sklearn_hist": ("contactguard.learners.sklearn_hist", "SklearnHist"),
    "xgboost": ("contactguard.learners.xgb", "Xgboost"),
    "lightgbm": ("contactguard.learners.lgbm", "Lightgbm"),
}
LIBRARIES = tuple(_MODULES)
METADATA_FILE = "metadata.json"
ONNX_FILE = "model.onnx"

__all__ = ["LIBRARIES", "Knobs", "Learner", "LoadedModel", "build", "get_learner", "load_model"]


def get_learner(library: str) -> type[Learner]:
    if library not in _MODULES:
        raise ModelError(f"unknown library {library!r}; expected one of: {', '.join(LIBRARIES)}")
    module, name = _MODULES[library]
    return getattr(importlib.import_module(module), name)  # type: ignore[no-any-return]


def build(library: str, knobs: Knobs | dict[str, Any], seed: int = 0, n_threads: int = 1) -> Learner:
    """An unfitted learner of ``library`` with the paper's knobs."""
    k = knobs if isinstance(knobs, Knobs) else Knobs.from_dict(knobs)
    return get_learner(library)(k, seed=seed, n_threads=n_threads)


class LoadedModel:
    """A trained model folder: the native model plus its metadata."""

    def __init__(self, learner: Learner, metadata: dict[str, Any], model_dir: Path) -> None:
        self.learner = learner
        self.metadata = metadata
        self.model_dir = model_dir

    @property
    def library(self) -> str:
        return str(self.metadata["library"])

    @property
    def feature_columns(self) -> list[str]:
        return list(self.metadata["feature_columns"])

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """Collision probability, float64 shape (n,), for features (n, F) in
        ``metadata["feature_columns"]`` order."""
        return self.learner.predict_proba(X)

    def __repr__(self) -> str:
        return f"LoadedModel({self.library!r}, {self.model_dir})"


def load_model(model_dir: str | Path, n_threads: int = 1) -> LoadedModel:
    """Load ``models/<library>/`` written by the train stage."""
    d = Path(model_dir)
    meta_path = d / METADATA_FILE
    if not meta_path.exists():
        raise ModelError(f"{meta_path}: not found; run 'contactguard stage train --library <library>' first")
    try:
        metadata = json.loads(meta_path.read_text())
    except json.JSONDecodeError as err:
        raise ModelError(f"{meta_path}: not valid JSON ({err.msg} at line {err.lineno}); retrain the model") from None
    for key in ("library", "native_file", "params", "feature_columns"):
        if key not in metadata:
            raise ModelError(f"{meta_path}: missing {key!r}; retrain the model")
    cls = get_learner(metadata["library"])
    learner = cls.load(d / metadata["native_file"], knobs=Knobs.from_dict(metadata["params"]), n_threads=n_threads)
    if learner.n_features != len(metadata["feature_columns"]):
        raise ModelError(
            f"{d}: the native model takes {learner.n_features} features but metadata.json lists "
            f"{len(metadata['feature_columns'])}; retrain the model"
        )
    return LoadedModel(learner, metadata, d)
