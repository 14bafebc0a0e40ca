"""A tiny synthetic offline dataset (the columns of data/processed/offline.parquet)."""

from __future__ import annotations

import numpy as np
import pytest

from support.tuning import make_offline


@pytest.fixture(scope="session")
def xy() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(X float32 (1200, 12), y (1200,), placement (1200,)): 3 placements x 4 s."""
    df, spec = make_offline(n_placements=3, duration_s=4.0, seed=11)
    return df[spec["feature_columns"]].to_numpy(np.float32), df["label"].to_numpy(), df["placement_id"].to_numpy()
