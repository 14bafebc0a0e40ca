"""``ingest``: every session of the configured source into data/interim/ (Parquet)
and reports/ingest.json, logged to MLflow.

The whole of data/interim/ is staged and renamed in one step: a refused
recording leaves the previous tables as they were.
"""

from __future__ import annotations

from contactguard import paths
from contactguard.config import load_params
from contactguard.io import atomic_path, write_report_atomically
from contactguard.recordings.ingest import ingest, repair_summary
from contactguard.tracking.runs import stage_run


def main() -> None:
    params = load_params()
    source = params.source
    with stage_run(params.mlflow, "ingest", params={"source": source.model_dump()}):
        import mlflow

        with atomic_path(paths.INTERIM) as staged:
            report = ingest(source, staged)
        write_report_atomically(report, paths.INGEST_REPORT, paths.TIMINGS)
        mlflow.log_metrics(
            {
                k: float(report[k])
                for k in ("n_sessions", "n_fbg", "n_frames", "n_motors", "n_ground_truth", "n_repairs", "elapsed_s", "mb_per_s", "messages_per_s")
                if report.get(k) is not None
            }
        )
        mlflow.log_dict(report, "ingest.json")
    for line in repair_summary(report):
        print(line)
    print(
        f"ingested {report['n_sessions']} session(s): {report['n_fbg']} FBG samples, {report['n_frames']} frames, "
        f"{report['n_repairs']} repair(s); see {paths.INGEST_REPORT}"
    )
