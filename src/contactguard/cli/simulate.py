"""``contactguard simulate``: write the simulated sessions to a folder, as MCAP
files or CSV session folders, with the settings of params.yaml (``sim``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Literal

import typer

from contactguard import paths
from contactguard.errors import ConfigError


def register(app: typer.Typer) -> None:
    @app.command("simulate")
    def simulate(
        out: Annotated[Path, typer.Option(help="folder to write the sessions into (replaced atomically)")] = paths.RAW_SIM,
        fmt: Annotated[str, typer.Option("--format", help="mcap (one file per session) or csv (one folder per session)")] = "mcap",
        placements: Annotated[int | None, typer.Option(help="offline obstacle places (default: sim.placements)")] = None,
        seed: Annotated[int | None, typer.Option(help="simulator seed (default: sim.seed)")] = None,
        workers: Annotated[int | None, typer.Option(help="worker processes (default: sim.workers)")] = None,
        params_file: Annotated[Path, typer.Option("--params", help="params file to read sim from")] = paths.PARAMS,
    ) -> None:
        """Simulate the rig's sessions (the simulate stage's data, without MLflow or DVC)."""
        from contactguard.config import load_params, with_overrides
        from contactguard.io import atomic_path
        from contactguard.rig.simulator import generate

        if fmt not in ("mcap", "csv"):
            raise ConfigError(f"--format {fmt!r}: expected 'mcap' or 'csv'")
        cfg = with_overrides(load_params(params_file).sim, {"placements": placements, "seed": seed}, "--placements/--seed")
        fmt_: Literal["mcap", "csv"] = "csv" if fmt == "csv" else "mcap"
        with atomic_path(out) as staged:
            staged.mkdir()
            summary = generate(cfg, staged, fmt_, workers)
        typer.echo(
            json.dumps(
                {k: summary[k] for k in ("offline_samples", "unseen_samples", "frames", "bytes", "wall_s", "solves_per_s")}
            )
        )
        typer.echo(f"wrote {len(summary['sessions'])} sessions to {out}")
