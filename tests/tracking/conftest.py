"""A temporary sqlite registry (one migrated database per test session, copied
per test) and a tiny real model in docs/architecture.md's models/<library>/ layout."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from contactguard.artifact import ModelMetadata, write_model

N_FEATURES = 4


@pytest.fixture(scope="session")
def features() -> np.ndarray:
    rng = np.random.default_rng(0)
    return rng.normal(size=(400, N_FEATURES)).astype(np.float32)


@pytest.fixture()
def make_model(tmp_path: Path, features: np.ndarray) -> Callable[..., tuple[Path, object]]:
    """Train a tiny GradientBoostingClassifier, export it to ONNX as the learners
    do (one float32 input, zipmap off, output "probabilities") and write
    ``<tmp>/models/<library>/`` with metadata.json."""

    def make(library: str = "sklearn_gbm", seed: int = 0) -> tuple[Path, object]:
        from skl2onnx import to_onnx
        from skl2onnx.common.data_types import FloatTensorType
        from sklearn.ensemble import GradientBoostingClassifier

        x = features
        y = (x[:, 0] + 0.5 * x[:, 1] > 0).astype(int)
        clf = GradientBoostingClassifier(n_estimators=10 + seed, max_depth=2, random_state=seed).fit(x, y)
        onx = to_onnx(
            clf,
            initial_types=[("input", FloatTensorType([None, N_FEATURES]))],
            options={id(clf): {"zipmap": False}},
            target_opset={"": 17, "ai.onnx.ml": 3},
        )
        d = tmp_path / "models" / f"{library}-{seed}" / library
        meta = ModelMetadata(
            library=library,
            feature_columns=[f"x{i}" for i in range(N_FEATURES)],
            channel_names=["f0_n0", "f1_n0", "f2_n0"],
            features={"kind": "raw"},
            params={"n_estimators": 10 + seed},
            data_hash="d" * 16,
            fit_time_s=0.5,
            thresholds={"on": 0.6, "off": 0.4, "min_hold_s": 0.25},
            wavelength_range_nm={"min": [1531.2, 1543.6, 1555.1], "max": [1538.9, 1550.8, 1562.3]},
        )
        write_model(d, onx.SerializeToString(), meta)
        return d, clf

    return make
