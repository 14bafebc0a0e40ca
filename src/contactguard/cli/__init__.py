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

from pathlib import Path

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


GO_BACK = "git restore params.yaml dvc.lock reports/ && dvc checkout"
"""How to return the workspace to the committed baseline after ``dvc exp run`` (README, "Configuration")."""


def experiment_in_workspace(root: Path = Path(".")) -> bool:
    """True when params.yaml differs from git's HEAD while conf/ does not: what ``dvc exp run -S``
    leaves (it composes params.yaml with the overrides and applies its results to the workspace)."""
    import subprocess

    def changed(path: str) -> bool | None:
        try:
            done = subprocess.run(["git", "diff", "--quiet", "HEAD", "--", path], cwd=root, capture_output=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return {0: False, 1: True}.get(done.returncode)

    return changed("params.yaml") is True and changed("conf") is False


@config_app.command("check")
def config_check(
    overrides: Annotated[
        list[str] | None, typer.Argument(help="overrides to try as 'dvc exp run -S' would, e.g. sim.placements=8")
    ] = None,
) -> None:
    """Say whether params.yaml is the composition of conf/ and validates; with OVERRIDES,
    whether conf/ composed with them validates (before a 'dvc exp run -S')."""
    import yaml

    from contactguard import paths
    from contactguard.config import compose, leaf_keys, load_params, params_from_dict

    if overrides:
        shown = " ".join(overrides)
        params_from_dict(compose(overrides), f"conf/ with {shown}", fix="fix the override")
        typer.echo(f"conf/ with {shown} composes and validates: dvc exp run " + " ".join(f"-S '{o}'" for o in overrides))
        return
    load_params()
    here, composed = leaf_keys(yaml.safe_load(paths.PARAMS.read_text())), leaf_keys(compose())
    if here == composed:
        typer.echo("params.yaml matches conf/")
        return
    differ = sorted(k for k in here.keys() | composed.keys() if here.get(k, "(none)") != composed.get(k, "(none)"))
    listed = ", ".join(f"{k}: {here.get(k, '(none)')!r} (conf/ {composed.get(k, '(none)')!r})" for k in differ[:3])
    listed += f" and {len(differ) - 3} more" if len(differ) > 3 else ""
    if experiment_in_workspace():
        raise ContactguardError(
            f"params.yaml holds an experiment's params, not conf/'s ({listed}): 'dvc exp run -S' applied its "
            f"results to the workspace. Go back to the commit with '{GO_BACK}', or keep them: set them in conf/ "
            "and run 'contactguard config compose'"
        )
    raise ContactguardError(
        f"params.yaml differs from conf/ ({listed}); run 'contactguard config compose' "
        f"(after a 'dvc exp run -S', '{GO_BACK}' goes back to the commit)"
    )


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
