"""Every path a stage reads or writes, in one place. Keep in step with dvc.yaml.

Paths are relative to the project root, which is the current directory (DVC
runs every stage from the folder that holds dvc.yaml).
"""

from __future__ import annotations

from pathlib import Path

PARAMS = Path("params.yaml")
CONF_DIR = Path("conf")

# simulate
RAW_SIM = Path("data/raw/sim")  # one MCAP file per session
RAW_SIM_CSV = Path("data/raw/sim_csv")  # the same sessions as CSV folders, on request

# ingest: one set of tables whatever the recording format
INTERIM = Path("data/interim")
SESSIONS = INTERIM / "sessions.parquet"
FBG = INTERIM / "fbg.parquet"
FRAMES = INTERIM / "frames.parquet"
MOTORS = INTERIM / "motors.parquet"
GROUND_TRUTH = INTERIM / "ground_truth.parquet"

# label
LABELS = Path("data/labels/labels.parquet")

# align
PROCESSED = Path("data/processed")
OFFLINE = PROCESSED / "offline.parquet"
UNSEEN = PROCESSED / "unseen.parquet"

# tune / train / evaluate
MODELS = Path("models")
REPORTS = Path("reports")
FIGURES = REPORTS / "figures"
BENCH = REPORTS / "bench"
TUNE_REPORTS = REPORTS / "tune"
PLOTS = REPORTS / "plots"
INGEST_REPORT = REPORTS / "ingest.json"
LABEL_REPORT = REPORTS / "label.json"
ALIGN_REPORT = REPORTS / "align.json"
COVERAGE_JSON = REPORTS / "coverage.json"  # free and contact seconds per bin of bend (align)
COVERAGE_MD = REPORTS / "coverage.md"
SIMULATE_REPORT = REPORTS / "simulate.json"
METRICS = REPORTS / "metrics.json"
MODEL_CARD = REPORTS / "model_card.md"


def model_dir(library: str) -> Path:
    return MODELS / library


def tune_report(library: str) -> Path:
    return TUNE_REPORTS / f"{library}.json"
