"""The README's promise to a lab: put CSV session folders and a manifest in a
folder, switch the `source` group, and the whole pipeline runs on them."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[1]

SMALL_RIG = [
    "experiment=quick",
    "sim.placements=2",
    "sim.offline_duration_s=14",
    "sim.offline_free_duration_s=14",
    "sim.offline_probe_sessions=1",
    "sim.offline_free_sessions=1",
    "sim.unseen=[{material:hand,count:1,duration_s:10},{material:foam,count:1,duration_s:10}]",
    "model.libraries=[lightgbm]",
    "evaluate.gates.min_balanced_accuracy=null",
]


def _cg(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    out = subprocess.run(
        [sys.executable, "-c", "from contactguard.cli import main; main()", *args],
        cwd=cwd, capture_output=True, text=True, timeout=600,
    )
    assert out.returncode == 0, f"contactguard {' '.join(args)} failed:\n{out.stdout}\n{out.stderr}"
    return out


def test_pipeline_runs_on_a_folder_of_csv_sessions_with_a_manifest(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # given: a lab's folder of CSV sessions that carry no metadata of their own
    # (no meta.json, no ground truth), described by a manifest
    project = tmp_path / "project"
    shutil.copytree(ROOT / "conf", project / "conf")
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{project / 'mlflow.db'}")
    _cg("config", "compose", *SMALL_RIG, cwd=project)
    lab = tmp_path / "lab"
    _cg("simulate", "--format", "csv", "--out", str(lab), "--workers", "1", cwd=project)
    rows = []
    for session in sorted(p for p in lab.iterdir() if p.is_dir()):
        meta = json.loads((session / "meta.json").read_text())
        (session / "meta.json").unlink()
        (session / "ground_truth.csv").unlink(missing_ok=True)
        rows.append([session.name, "", meta["role"], meta["material"], meta["placement_id"]])
    with (lab / "manifest.csv").open("w", newline="") as f:
        csv.writer(f).writerows([["recording", "session_id", "role", "material", "placement_id"], *rows])

    # when: the one config switch, then every stage after simulate
    _cg("config", "compose", *SMALL_RIG, "source=folder", f"source.path={lab}", cwd=project)
    for stage in (["ingest"], ["label"], ["align"], ["tune", "--library", "lightgbm"],
                  ["train", "--library", "lightgbm"], ["evaluate"]):
        _cg("stage", *stage, cwd=project)

    # then: the lab's sessions went where the manifest said, and a model was
    # trained on the offline ones, evaluated on the unseen ones and registered
    sessions = pd.read_parquet(project / "data/interim/sessions.parquet")
    assert set(sessions["source_format"]) == {"csv"}
    assert sorted(sessions["role"]) == sorted(r[2] for r in rows)
    offline = pd.read_parquet(project / "data/processed/offline.parquet")
    unseen = pd.read_parquet(project / "data/processed/unseen.parquet")
    # two places, the stylus session and the free sweeps
    assert sorted(offline["placement_id"].unique()) == ["free0", "p0", "p1", "probe0"]
    assert set(unseen["material"]) == {"hand", "foam"}
    assert (unseen["gt_contact"] == -1).all(), "no ground truth was given, so none may appear"
    assert 0 < offline["label"].mean() < 1, "the camera labelled both contact and free motion"
    metrics = json.loads((project / "reports/metrics.json").read_text())
    assert "lightgbm" in json.dumps(metrics)
    assert (project / "models/lightgbm/model.onnx").exists()
    summary = _cg("summary", cwd=project)
    assert "lightgbm" in summary.stdout
