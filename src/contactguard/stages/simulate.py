"""Stage ``simulate``: the rig simulator writes every session of the default
dataset as one MCAP file under data/raw/sim/ (the whole folder atomically),
and its figures to reports/simulate.json and MLflow."""

from __future__ import annotations

from contactguard import paths
from contactguard.config import load_params
from contactguard.io import atomic_path, write_report_atomically


def main() -> None:
    import mlflow

    from contactguard.rig.simulator import generate
    from contactguard.tracking.runs import stage_run

    params = load_params()
    cfg = params.sim
    with stage_run(params.mlflow, "simulate", params={"sim": cfg.model_dump()}):
        with atomic_path(paths.RAW_SIM) as staged:
            staged.mkdir()
            summary = generate(cfg, staged, "mcap")
        write_report_atomically(summary, paths.SIMULATE_REPORT, paths.TIMINGS)
        metrics = {
            "offline_samples": summary["offline_samples"],
            "unseen_samples": summary["unseen_samples"],
            "frames": summary["frames"],
            "bytes": summary["bytes"],
            "wall_s": summary["wall_s"],
            "solves_per_s": summary["solves_per_s"],
            "offline_contact_fraction": summary["offline"]["contact_fraction"],
            "offline_lost_peak_fraction": summary["offline"]["lost_peak_fraction"],
        }
        for material, row in summary["unseen"].items():
            metrics[f"unseen_{material}_contact_fraction"] = row["contact_fraction"]
        mlflow.log_metrics(metrics)
        mlflow.log_artifact(str(paths.SIMULATE_REPORT))
