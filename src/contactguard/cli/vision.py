"""``contactguard vision inspect``: try the ``vision`` settings on one recording
before labelling a whole folder (docs/recordings.md, "Labelling your own camera")."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from contactguard import paths
from contactguard.errors import ConfigError

vision_app = typer.Typer(help="The vision labels (config group `vision`) on a lab's own camera.", no_args_is_help=True)


def parse_settings(settings: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` pairs (a ``vision.`` prefix allowed) with YAML values, as
    ``contactguard config compose vision.KEY=VALUE`` takes them."""
    import yaml

    out: dict[str, Any] = {}
    for item in settings:
        key, sep, value = item.partition("=")
        key = key.strip().removeprefix("vision.")
        if not sep or not key:
            raise ConfigError(f"{item!r}: expected a vision setting as KEY=VALUE, e.g. foreground=bright or threshold=135")
        out[key] = yaml.safe_load(value)
    return out


def register(app: typer.Typer) -> None:
    app.add_typer(vision_app, name="vision")

    @vision_app.command("inspect")
    def inspect(
        recording: Annotated[Path, typer.Argument(help="an MCAP file or a CSV session folder")],
        settings: Annotated[
            list[str] | None, typer.Argument(help="vision settings to try instead of params.yaml's, e.g. foreground=bright threshold=135")
        ] = None,
        out: Annotated[Path, typer.Option(help="folder for the montage PNG and the JSON summary")] = paths.REPORTS / "vision",
        frames: Annotated[int, typer.Option(min=1, max=48, help="frames in the montage")] = 12,
        strict: Annotated[bool, typer.Option(help="exit 1 when anything looks wrong (for scripts)")] = False,
        params_file: Annotated[Path, typer.Option("--params", help="params file to read vision and source from")] = paths.PARAMS,
    ) -> None:
        """Label every frame of RECORDING, draw a montage of sampled frames with the
        segmentation and label over them, and warn when the result looks wrong."""
        from contactguard.config import load_params, with_overrides
        from contactguard.io import write_json_atomically
        from contactguard.online.sources import read_recording
        from contactguard.vision.inspection import inspect_frames, montage

        params = load_params(params_file)
        changes = parse_settings(settings or [])
        unknown = sorted(set(changes) - set(type(params.vision).model_fields))
        if unknown:
            raise ConfigError(f"vision.{unknown[0]}: no such vision setting; conf/vision/default.yaml lists them (docs/labels.md explains each)")
        cfg = with_overrides(params.vision, changes, "vision inspect", "give another value")
        session = read_recording(recording, params.source)
        result = inspect_frames(session.frames, cfg, source=str(recording))
        name = recording.name if recording.is_dir() else recording.stem
        png = montage(session.frames, result, cfg, out / f"{name}.png", frames, f"{recording} ({session.meta.session_id})")
        summary = {"recording": str(recording), "session_id": session.meta.session_id, "settings": changes, **result.to_dict(),
                   "montage": str(png) if png else None, "vision": cfg.model_dump(mode="json")}
        write_json_atomically(summary, out / f"{name}.json")
        typer.echo(result.summary())
        for line in result.warnings:
            typer.echo(f"warning: {line}", err=True)
        if png is not None:
            typer.echo(f"wrote {png} and {out / f'{name}.json'}")
        if not result.warnings:
            shown = " ".join(f"-S vision.{k}={v if isinstance(v, str) else json.dumps(v)}" for k, v in changes.items())
            hint = f"; to use them: dvc exp run {shown}, or set them in conf/vision/ and run 'contactguard config compose'" if changes else ""
            typer.echo(f"no warning: look at the montage to confirm{hint}")
        elif strict:
            raise typer.Exit(1)
