"""End to end, slow: every library through tune and train with MLflow, and the
stage commands as DVC runs them, in a temporary project."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from contactguard import paths, training
from contactguard.learners import LIBRARIES

from support.params import ROOT, stage_params
from support.tuning import make_offline

pytestmark = pytest.mark.slow


@pytest.mark.parametrize("library", LIBRARIES)
def test_every_library_tunes_and_trains(project: Path, offline, library: str) -> None:
    p = stage_params()
    out = training.tune(p, library, offline)
    meta = training.train(p, library, offline)
    assert meta["params"] == out["chosen"]["params"]
    model = training.load_native(paths.model_dir(library))
    acc = float(np.mean((model.predict_proba(offline.X) >= 0.5) == offline.y))
    assert acc > 0.9


def test_stage_commands_run_in_a_project(tmp_path: Path) -> None:
    shutil.copytree(ROOT / "conf", tmp_path / "conf")
    shutil.copy(ROOT / "params.yaml", tmp_path / "params.yaml")
    df, spec = make_offline(n_placements=3, duration_s=5.0, seed=2)
    (tmp_path / "data/processed").mkdir(parents=True)
    df.to_parquet(tmp_path / "data/processed/offline.parquet")
    (tmp_path / "data/processed/dataset.json").write_text(json.dumps(spec))
    env = {
        "MLFLOW_TRACKING_URI": f"sqlite:///{tmp_path / 'mlflow.db'}",
        "PATH": str(Path(sys.executable).parent),
        "PYTHONPATH": os.environ.get("PYTHONPATH", ""),  # the code under test, where it is not installed
    }
    params = yaml.safe_load((tmp_path / "params.yaml").read_text())
    params["model"]["libraries"] = ["lightgbm"]
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    for stage, library in (("tune", ["--library", "lightgbm"]), ("tune_table", []), ("train", ["--library", "lightgbm"])):
        out = subprocess.run(
            [sys.executable, "-c", "from contactguard.cli import main; main()", "stage", stage, *library],
            cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300,
        )
        assert out.returncode == 0, out.stderr[-2000:]
    report = json.loads((tmp_path / "reports/tune/lightgbm.json").read_text())
    assert report["data"]["rows_total"] == 1500
    meta = json.loads((tmp_path / "models/lightgbm/metadata.json").read_text())
    assert meta["params"] == report["chosen"]["params"] and len(meta["data_hash"]) == 64
    assert (tmp_path / "reports/plots/tune/lightgbm_learning_curves.csv").exists()
    assert "| lightgbm |" in (tmp_path / "reports/tune/table.md").read_text()
