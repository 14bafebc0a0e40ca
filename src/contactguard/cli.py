"""The ``contactguard`` command."""

from __future__ import annotations

import importlib
import sys
from typing import Annotated

import typer

from contactguard.errors import ContactguardError
from contactguard.stages import STAGES

app = typer.Typer(
    help="Collision detection for continuum manipulators from FBG strain, with sonified feedback.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
config_app = typer.Typer(help="The Hydra configuration in conf/ and its composition params.yaml.", no_args_is_help=True)
app.add_typer(config_app, name="config")

# Packages that add their own commands: each module has ``register(app)``.
COMMAND_MODULES = (
    "contactguard.rig.commands",
    "contactguard.online.commands",
    "contactguard.evaluation.commands",
    "contactguard.tracking.commands",
)


@app.command("stage")
def stage(
    name: Annotated[str, typer.Argument(help=f"one of: {', '.join(STAGES)}")],
    library: Annotated[str | None, typer.Option(help="the learning library, for tune and train")] = None,
) -> None:
    """Run one pipeline stage (this is what dvc.yaml calls)."""
    if name not in STAGES:
        raise ContactguardError(f"unknown stage {name!r}; expected one of: {', '.join(STAGES)}")
    module = importlib.import_module(f"contactguard.stages.{name}")
    if library is None:
        module.main()
    else:
        module.main(library=library)


@config_app.command("compose")
def config_compose(
    overrides: Annotated[list[str] | None, typer.Argument(help="Hydra overrides, e.g. sim.placements=8")] = None,
) -> None:
    """Rewrite params.yaml from conf/ (with optional overrides)."""
    from contactguard.config import write_params

    path = write_params(overrides or [])
    typer.echo(f"wrote {path}")


@config_app.command("check")
def config_check() -> None:
    """Fail when params.yaml differs from the composition of conf/ or does not validate."""
    import yaml

    from contactguard import paths
    from contactguard.config import compose, load_params

    load_params()
    if yaml.safe_load(paths.PARAMS.read_text()) != compose():
        raise ContactguardError("params.yaml differs from conf/; run 'contactguard config compose'")
    typer.echo("params.yaml matches conf/")


def _register_commands() -> None:
    for modname in COMMAND_MODULES:
        try:
            module = importlib.import_module(modname)
        except ModuleNotFoundError as err:
            if err.name == modname:
                continue
            raise
        module.register(app)


_register_commands()


def main() -> None:
    try:
        app(standalone_mode=False)
    except ContactguardError as err:
        typer.echo(f"error: {err}", err=True)
        sys.exit(2)
    except (typer.Exit, SystemExit) as exc:
        code = getattr(exc, "exit_code", getattr(exc, "code", 0))
        sys.exit(code or 0)
    except typer.Abort:
        typer.echo("aborted", err=True)
        sys.exit(130)
    except Exception as err:  # click usage errors
        import click

        if isinstance(err, click.ClickException):
            err.show()
            sys.exit(2)
        raise
