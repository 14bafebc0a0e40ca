"""The ``contactguard`` command: one module per command group.

``stage`` runs a DVC stage (``contactguard.stages``), ``config`` composes and
checks ``params.yaml``; :mod:`.simulate`, :mod:`.online` (run, sonify, demo),
:mod:`.summary`, :mod:`.registry` (models, promote) and :mod:`.vision`
(vision inspect) add theirs. Options given on the command line go through
:func:`contactguard.config.with_overrides`; every user error is printed as
one line by :func:`main`, which also sets up the console
(:mod:`contactguard.console`: log lines, MLflow kept quiet).
"""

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


from contactguard.cli import online, registry, simulate, summary, vision  # noqa: E402 (they register on app)

for _group in (simulate, online, summary, registry, vision):
    _group.register(app)


def format_user_error(err: ContactguardError) -> str:
    """How the command line shows a user's error: one line, no traceback."""
    return f"error: {err}"


def main() -> None:
    from contactguard.console import configure_logging, quiet_libraries

    quiet_libraries()
    configure_logging()
    try:
        # without standalone mode click returns a typer.Exit's code instead of exiting with it
        code = app(standalone_mode=False)
        if isinstance(code, int) and code:
            sys.exit(code)
    except ContactguardError as err:
        typer.echo(format_user_error(err), err=True)
        sys.exit(2)
    except (typer.Exit, SystemExit) as exc:
        code = getattr(exc, "exit_code", getattr(exc, "code", 0))
        sys.exit(code or 0)
    except typer.Abort:
        typer.echo("aborted", err=True)
        sys.exit(130)
    except Exception as err:
        if isinstance(err, _usage_errors()):
            # a mistyped command, an unknown option, a missing argument: one line, exit 2
            text = err.format_message().strip()
            message = text.splitlines()[0].rstrip(".") if text else type(err).__name__
            typer.echo(f"error: {message}; 'contactguard --help' lists the commands and 'contactguard COMMAND --help' their options", err=True)
            sys.exit(2)
        raise


def _usage_errors() -> tuple[type[Exception], ...]:
    """The exception classes a command-line usage error arrives as: typer 0.29
    raises from its own bundled click (``typer.TyperException``), older typer
    from click itself."""
    import click

    return (click.ClickException, getattr(typer, "TyperException", click.ClickException))
