"""A small synthetic world for the evaluation tests: unseen sessions with known
contacts, tiny real models (sklearn GBM exported to ONNX, as the learners do)
and tune reports. (A module, not conftest, so tests can import its constants.)"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pandas as pd

from contactguard.artifact import ModelMetadata, write_model

ROOT = Path(__file__).resolve().parents[2]
FEATURES = ["f0", "f1", "f2"]
CHANNELS = [f"f{i}_n{j}" for i in range(3) for j in range(3)]  # the tiny models' sensor layout
RATE_HZ = 100.0
LAG_SAMPLES = 3  # the camera label starts this many samples after the true contact


def session(
    sid: str,
    material: str,
    contacts: list[tuple[float, float]],
    duration_s: float = 20.0,
    amplitude: float = 1.5,
    with_truth: bool = True,
    seed: int = 0,
) -> pd.DataFrame:
    """One unseen session at 100 Hz: ``f0`` rises by ``amplitude`` during a contact."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * RATE_HZ)
    t_ns = (np.arange(n) * 1e9 / RATE_HZ).astype(np.int64) + 1_700_000_000_000_000_000
    truth = np.zeros(n, dtype=np.int8)
    for a, b in contacts:
        truth[int(a * RATE_HZ) : int(b * RATE_HZ)] = 1
    label = np.roll(truth, LAG_SAMPLES)
    label[:LAG_SAMPLES] = 0
    x = rng.normal(0, 0.15, size=(n, len(FEATURES)))
    x[:, 0] += amplitude * truth
    df = pd.DataFrame(x, columns=FEATURES)
    df.insert(0, "t_ns", t_ns)
    df.insert(0, "role", "unseen")
    df.insert(0, "material", material)
    df.insert(0, "placement_id", f"p-{sid}")
    df.insert(0, "session_id", sid)
    df["label"] = label
    df["gt_contact"] = truth if with_truth else np.full(n, -1, dtype=np.int8)
    return df


def unseen_sessions() -> pd.DataFrame:
    return pd.concat(
        [
            session("u-abs", "abs", [(2, 4), (8, 10), (14, 16)], seed=1),
            session("u-gelatin", "gelatin", [(3, 6), (11, 13)], seed=2),
            session("u-hand", "hand", [(5, 7), (12, 15)], amplitude=1.0, seed=3, with_truth=False),
        ],
        ignore_index=True,
    )


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def train_tiny_model(
    out: Path,
    library: str,
    seed: int = 0,
    noise_labels: bool = False,
    thresholds: dict | None = None,
    out_of_fold: dict | None = None,
    channel_names: list[str] | None = None,
) -> tuple[Path, object]:
    """A real GradientBoostingClassifier on offline-like data, written as
    docs/architecture.md's models/<library>/ (model.onnx + metadata.json).
    ``noise_labels`` trains on random labels: a model that must fail the gates;
    ``out_of_fold`` is written as the out-of-fold figures train would measure."""
    from skl2onnx import to_onnx
    from skl2onnx.common.data_types import FloatTensorType
    from sklearn.ensemble import GradientBoostingClassifier

    offline = pd.concat([session(f"o{i}", "abs", [(2, 5), (9, 12)], seed=100 + i + seed) for i in range(2)])
    x = offline[FEATURES].to_numpy(np.float32)
    y = offline["label"].to_numpy()
    if noise_labels:
        y = np.random.default_rng(seed).integers(0, 2, len(y))
    clf = GradientBoostingClassifier(n_estimators=15, max_depth=2, random_state=seed).fit(x, y)
    onx = to_onnx(
        clf,
        initial_types=[("input", FloatTensorType([None, len(FEATURES)]))],
        options={id(clf): {"zipmap": False}},
        target_opset={"": 17, "ai.onnx.ml": 3},
    )
    d = out / library
    meta = ModelMetadata(
        library=library,
        feature_columns=FEATURES,
        channel_names=channel_names or CHANNELS,
        features={"kind": "synthetic"},
        params={"n_estimators": 15, "max_depth": 2},
        data_hash=hashlib.sha256(offline.to_csv().encode()).hexdigest()[:16],
        fit_time_s=0.1 + seed,
        thresholds=thresholds or {"on": 0.6, "off": 0.4, "min_hold_s": 0.1},
        cv={} if out_of_fold is None else {"out_of_fold": out_of_fold},
    )
    write_model(d, onx.SerializeToString(), meta)
    return d, clf


def tune_report(path: Path, mean: float, select_by: str = "grouped") -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    other = "kfold" if select_by == "grouped" else "grouped"
    path.write_text(
        json.dumps({"select_by": select_by, "chosen": {select_by: {"mean": mean, "std": 0.01}, other: {"mean": mean + 0.01, "std": 0.005}}})
    )
