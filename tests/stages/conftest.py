"""Fixtures for the evaluation tests: a temporary sqlite registry and a
temporary project holding the synthetic world of :mod:`support.world`."""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from support.world import CHANNELS, FEATURES, train_tiny_model, tune_report, unseen_sessions

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture()
def make_project(registry_uri: str, tmp_path: Path) -> Callable[..., Path]:
    """A temporary project root holding conf/, params.yaml (with ``libraries``),
    the unseen table, trained models and tune reports."""

    def build(libraries: dict[str, dict], gates: dict | None = None) -> Path:
        import yaml

        shutil.copytree(ROOT / "conf", tmp_path / "conf", dirs_exist_ok=True)
        params = yaml.safe_load((ROOT / "params.yaml").read_text())
        params["model"]["libraries"] = list(libraries)
        params["model"]["n_threads"] = 1
        params["evaluate"]["gates"].update(gates or {})
        (tmp_path / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
        processed = tmp_path / "data/processed"
        processed.mkdir(parents=True, exist_ok=True)
        unseen_sessions().to_parquet(processed / "unseen.parquet", index=False)
        (processed / "dataset.json").write_text(json.dumps({"feature_columns": FEATURES, "channel_names": CHANNELS, "features": {"kind": "synthetic"}, "label": "label"}))
        for lib, spec in libraries.items():
            train_tiny_model(
                tmp_path / "models", lib, seed=spec.get("seed", 0), noise_labels=spec.get("noise", False),
                out_of_fold=spec.get("out_of_fold"),
            )
            tune_report(tmp_path / "reports/tune" / f"{lib}.json", spec["cv"])
        return tmp_path

    return build
