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
DATASET_JSON = PROCESSED / "dataset.json"  # the feature columns and the spec that made them

# tune / train / evaluate
MODELS = Path("models")
REPORTS = Path("reports")
FIGURES = REPORTS / "figures"
BENCH = REPORTS / "bench"
TUNE_REPORTS = REPORTS / "tune"
TUNE_TABLE = TUNE_REPORTS / "table.md"  # every library side by side (the tune_table stage)
PLOTS = REPORTS / "plots"
TUNE_CURVES = PLOTS / "tune"
INGEST_REPORT = REPORTS / "ingest.json"
LABEL_REPORT = REPORTS / "label.json"
ALIGN_REPORT = REPORTS / "align.json"
COVERAGE_JSON = REPORTS / "coverage.json"  # free and contact seconds per bin of bend (align)
COVERAGE_MD = REPORTS / "coverage.md"
SIMULATE_REPORT = REPORTS / "simulate.json"
TIMINGS = REPORTS / "timings"  # wall times and rates of the last run of each stage (gitignored; also in MLflow)
METRICS = REPORTS / "metrics.json"  # every figure of evaluate, nested numbers only (a plain output)
SUMMARY_METRICS = REPORTS / "summary_metrics.json"  # DVC's only metrics file: what dvc exp show compares
PROMOTION = REPORTS / "promotion.json"  # the registry decision, in words
MODEL_CARD = REPORTS / "model_card.md"
EVALUATE_FIGURES = FIGURES / "evaluate"  # PNG: timeline_<library>, roc, confusion, per_kind
ROC = PLOTS / "evaluate" / "roc"  # <library>.json: fpr, tpr, threshold rows for DVC


def model_dir(library: str) -> Path:
    return MODELS / library


def tune_report(library: str) -> Path:
    return TUNE_REPORTS / f"{library}.json"


def tune_markdown(library: str) -> Path:
    return TUNE_REPORTS / f"{library}.md"


def curves_csv(library: str) -> Path:
    return TUNE_CURVES / f"{library}_learning_curves.csv"


def curves_png(library: str) -> Path:
    return TUNE_CURVES / f"{library}_learning_curves.png"
