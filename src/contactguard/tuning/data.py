"""The offline dataset as the learners see it: X (float32), y, placement groups.

Reads ``data/processed/offline.parquet`` and its ``dataset.json``; the feature
columns come from ``dataset.json`` only, so ground truth (``gt_contact``) and
clocks (``t_ns``) can never become features.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from contactguard.io import read_json, sha256_file as file_sha256
from contactguard.errors import DatasetError

NEVER_FEATURES = (
    "gt_contact", "t_ns", "label", "session_id", "placement_id", "material", "role", "label_s_mm", "gt_s_mm", "gt_force_n",
)
# regression targets the dataset may carry (NaN where not labelled): the vision
# contact location, the true one, the force label
TARGET_COLUMNS = ("label_s_mm", "gt_s_mm", "gt_force_n")
DATASET_JSON = "dataset.json"


@dataclass(frozen=True)
class OfflineData:
    X: np.ndarray  # float32 (n, F)
    y: np.ndarray  # int32 (n,)
    groups: np.ndarray  # placement per row (n,)
    spec: dict[str, Any]  # dataset.json
    data_hash: str  # sha256 of offline.parquet
    path: Path
    # where each row comes from, for event metrics (None when the table has no such columns)
    sessions: np.ndarray | None = None  # session_id per row
    t_ns: np.ndarray | None = None  # int64 sample time per row
    # simulator truth per row (-1 where none), for event metrics only: never a feature
    gt_contact: np.ndarray | None = None
    # regression targets per row (TARGET_COLUMNS the table has; NaN where not labelled)
    targets: dict[str, np.ndarray] | None = None
    # the location and force regressors' inputs, float32 (n, F + E): the
    # feature columns then dataset.json's regressor_columns (inputs only they
    # read, NaN where a sample has none); None: they read X
    X_regressor: np.ndarray | None = None

    @property
    def feature_columns(self) -> list[str]:
        return list(self.spec["feature_columns"])

    @property
    def regressor_columns(self) -> list[str]:
        """The inputs after the feature columns that only the regressors read (none: [])."""
        return list(self.spec.get("regressor_columns") or [])

    @property
    def X_targets(self) -> np.ndarray:
        """The regressors' input matrix: :attr:`X_regressor`, else :attr:`X`."""
        return self.X if self.X_regressor is None else self.X_regressor

    def subset(self, rows: np.ndarray) -> OfflineData:
        return OfflineData(
            self.X[rows], self.y[rows], self.groups[rows], self.spec, self.data_hash, self.path,
            None if self.sessions is None else self.sessions[rows],
            None if self.t_ns is None else self.t_ns[rows],
            None if self.gt_contact is None else self.gt_contact[rows],
            None if self.targets is None else {k: v[rows] for k, v in self.targets.items()},
            None if self.X_regressor is None else self.X_regressor[rows],
        )


def read_spec(path: str | Path) -> dict[str, Any]:
    p = Path(path)
    spec = read_json(p, DatasetError, "run 'dvc repro align' to build the dataset")
    features = spec.get("feature_columns")
    if not isinstance(features, list) or not features:
        raise DatasetError(f"{p}: expected a non-empty list 'feature_columns'")
    forbidden = sorted((set(features) | set(spec.get("regressor_columns") or [])) & set(NEVER_FEATURES))
    if forbidden:
        raise DatasetError(f"{p}: feature_columns include {forbidden}, which must never be features")
    return spec  # type: ignore[no-any-return]


def from_frame(df: pd.DataFrame, spec: dict[str, Any], source: str = "offline", data_hash: str = "") -> OfflineData:
    features = list(spec["feature_columns"])
    extra = list(spec.get("regressor_columns") or [])
    label = spec.get("label", "label")
    group = spec.get("group", "placement_id")
    missing = [c for c in [*features, *extra, label, group] if c not in df.columns]
    if missing:
        raise DatasetError(f"{source}: missing columns {missing}; rebuild the dataset ('dvc repro align')")
    if df.empty:
        raise DatasetError(f"{source}: no rows; the offline sessions produced no labelled samples")
    X = np.ascontiguousarray(df[features].to_numpy(dtype=np.float32))
    if not np.isfinite(X).all():
        bad_row = int(np.argwhere(~np.isfinite(X))[0][0])
        bad_col = features[int(np.argwhere(~np.isfinite(X))[0][1])]
        raise DatasetError(f"{source}: non-finite feature {bad_col!r} at row {bad_row}; the dataset must drop or fill lost peaks")
    y = df[label].to_numpy().astype(np.int32)
    if set(np.unique(y).tolist()) - {0, 1}:
        raise DatasetError(f"{source}: column {label!r} must hold 0/1")
    timed = {"session_id", "t_ns"} <= set(df.columns)
    return OfflineData(
        X, y, df[group].astype(str).to_numpy(), spec, data_hash, Path(source),
        df["session_id"].astype(str).to_numpy() if timed else None,
        df["t_ns"].to_numpy(dtype=np.int64) if timed else None,
        df["gt_contact"].to_numpy(dtype=np.int8) if "gt_contact" in df.columns else None,
        {c: df[c].to_numpy(dtype=np.float64) for c in TARGET_COLUMNS if c in df.columns},
        np.ascontiguousarray(np.hstack([X, df[extra].to_numpy(dtype=np.float32)])) if extra else None,
    )


def load_offline(parquet: str | Path, spec_path: str | Path | None = None) -> OfflineData:
    p = Path(parquet)
    if not p.exists():
        raise DatasetError(f"{p}: not found; run 'dvc repro align' to build the dataset")
    spec = read_spec(spec_path or p.parent / DATASET_JSON)
    df = pd.read_parquet(p)
    data = from_frame(df, spec, str(p), file_sha256(p))
    return dataclasses.replace(data, path=p)


def sample_rows(n_rows: int, max_rows: int | None, seed: int) -> np.ndarray:
    """Sorted indices of a seeded random subset of at most ``max_rows`` rows."""
    if max_rows is None or n_rows <= max_rows:
        return np.arange(n_rows)
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(n_rows, size=max_rows, replace=False))
