"""A trained model as the evaluation sees it: ``models/<library>/`` (model.onnx +
metadata.json, see docs/architecture.md), run with onnxruntime."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from contactguard.io import sha256_file as sha256_of
from contactguard.decision import Thresholds
from contactguard.errors import ModelError

PROBABILITIES = "probabilities"  # the ONNX output: [N, 2], column 1 = collision


def read_metadata(model_dir: str | Path) -> dict[str, Any]:
    path = Path(model_dir) / "metadata.json"
    if not path.exists():
        raise ModelError(f"{path}: not found; train the model first ('dvc repro train')")
    try:
        meta = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ModelError(f"{path}: not valid JSON ({err.msg}, line {err.lineno}); retrain with 'dvc repro train'") from None
    for key in ("library", "feature_columns", "thresholds"):
        if key not in meta:
            raise ModelError(f"{path}: key {key!r} is missing; retrain with 'dvc repro train'")
    return meta


class OnnxProbabilities:
    """Collision probability from an ONNX model: one float32 input [N, F], output
    ``probabilities`` [N, 2]."""

    def __init__(self, onnx_path: str | Path, n_threads: int = 1) -> None:
        import onnxruntime as ort

        self.path = Path(onnx_path)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = n_threads
        opts.inter_op_num_threads = 1
        try:
            self._session = ort.InferenceSession(str(self.path), opts, providers=["CPUExecutionProvider"])
        except Exception as err:  # onnxruntime raises its own untyped errors for a bad file
            raise ModelError(f"{self.path}: onnxruntime cannot load it ({type(err).__name__}); retrain with 'dvc repro train'") from None
        inputs = self._session.get_inputs()
        if len(inputs) != 1:
            raise ModelError(f"{self.path}: expected one input, found {len(inputs)}")
        self._input = inputs[0].name
        outputs = [o.name for o in self._session.get_outputs()]
        if PROBABILITIES not in outputs:
            raise ModelError(f"{self.path}: no output named {PROBABILITIES!r} (found {outputs}); export with zipmap disabled")
        self.n_features = inputs[0].shape[1] if len(inputs[0].shape) == 2 else None

    def matrix(self, x: np.ndarray) -> np.ndarray:
        """The model's ``probabilities`` output as it is: [N, 2] float32."""
        x = np.ascontiguousarray(x, dtype=np.float32)
        (proba,) = self._session.run([PROBABILITIES], {self._input: x})
        proba = np.asarray(proba)
        if proba.ndim != 2 or proba.shape[1] != 2:
            raise ModelError(f"{self.path}: output {PROBABILITIES!r} has shape {proba.shape}, expected [N, 2]")
        return proba

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """P(collision) per row, shape (N,), float64."""
        return self.matrix(x)[:, 1].astype(np.float64)


@dataclass
class TrainedModel:
    """One library's trained model: its metadata and a probability function."""

    library: str
    directory: Path
    metadata: dict[str, Any]
    predict: OnnxProbabilities

    @property
    def feature_columns(self) -> list[str]:
        return list(self.metadata["feature_columns"])

    @property
    def thresholds(self) -> Thresholds:
        return Thresholds.from_dict(self.metadata["thresholds"])

    @property
    def onnx_path(self) -> Path:
        return self.predict.path

    def probabilities(self, table: pd.DataFrame) -> np.ndarray:
        missing = [c for c in self.feature_columns if c not in table.columns]
        if missing:
            raise ModelError(
                f"{self.directory}: feature columns {missing[:3]} are not in the unseen table; "
                "the model and the dataset disagree, rerun 'dvc repro'"
            )
        return self.predict(table[self.feature_columns].to_numpy(dtype=np.float32))


def load_trained(model_dir: str | Path, n_threads: int = 1) -> TrainedModel:
    """Load ``models/<library>/``, refusing a model.onnx whose sha256 differs from metadata.json's."""
    directory = Path(model_dir)
    meta = read_metadata(directory)
    onnx_path = directory / meta.get("onnx_file", "model.onnx")
    if not onnx_path.exists():
        raise ModelError(f"{onnx_path}: not found; retrain with 'dvc repro train'")
    expected = meta.get("onnx_sha256")
    if expected and sha256_of(onnx_path) != expected:
        raise ModelError(f"{onnx_path}: sha256 differs from metadata.json's onnx_sha256; the files do not belong together, retrain with 'dvc repro train'")
    predict = OnnxProbabilities(onnx_path, n_threads=n_threads)
    if isinstance(predict.n_features, int) and predict.n_features != len(meta["feature_columns"]):
        raise ModelError(
            f"{onnx_path}: takes {predict.n_features} features but metadata.json lists {len(meta['feature_columns'])}"
        )
    return TrainedModel(str(meta["library"]), directory, meta, predict)
