"""Registry commands: ``contactguard models`` (versions, aliases, history) and
``contactguard promote VERSION`` (move an alias by hand, recorded)."""

from __future__ import annotations

import getpass
from pathlib import Path
from typing import Annotated, Any

import typer

from contactguard.errors import RegistryError


def _client_and_name(name: str | None) -> tuple[Any, str, str]:
    from contactguard.config import load_params
    from contactguard.tracking import registry

    mlflow_cfg = load_params().mlflow
    uri = mlflow_cfg.resolved_tracking_uri()
    if uri.startswith("sqlite:///"):
        db = Path(uri.removeprefix("sqlite:///"))
        if not db.exists():
            raise RegistryError(f"no registry at {db} yet; run the pipeline ('make run' or 'dvc repro') to register models")
    return registry.connect(uri), name or mlflow_cfg.registered_model, uri


def _f(figures: dict[str, float], key: str, fmt: str) -> str:
    v = figures.get(key)
    return "-" if v is None else format(v, fmt)


def _layout(layout: str | None) -> str:
    """``9 channels, 21 features`` -> ``9ch/21f`` (narrow), ``?`` where unknown."""
    parts = (layout or "").replace(",", "").split()
    if len(parts) == 4 and parts[1] == "channels" and parts[3] == "features":
        return f"{parts[0]}ch/{parts[2]}f"
    return "?"


def register(app: typer.Typer) -> None:
    @app.command("models")
    def models(
        name: Annotated[str | None, typer.Option(help="registered model (default: mlflow.registered_model)")] = None,
        show_history: Annotated[bool, typer.Option("--history", help="also list every promotion to champion")] = False,
    ) -> None:
        """List the registered versions: library, channel layout, scores, gates, experiment and aliases."""
        from rich.console import Console

        from contactguard.console import compact_table
        from contactguard.tracking import registry

        client, name, uri = _client_and_name(name)
        by_version: dict[str, list[str]] = {}
        for alias, v in registry.aliases(client, name).items():
            by_version.setdefault(v, []).append(alias)
        table = compact_table(
            f"{name} at {uri}",
            (
                ("ver", True),
                ("library", False),
                ("layout", False),
                ("CV", True),
                ("bal.acc", True),
                ("p95ms", True),
                ("FA/min", True),
                ("gates", False),
                ("experiment", False),
                ("aliases", False),
            ),
        )
        versions = registry.list_versions(client, name)
        layouts = {}
        for mv in versions:
            tags = dict(mv.tags or {})
            layouts[str(mv.version)] = registry.version_layout(name, mv, uri)
            figures = registry.version_figures(client, mv)
            gates = {"true": "pass", "false": "fail"}.get(tags.get("gates_passed", ""), "-")
            table.add_row(
                str(mv.version),
                tags.get("library", "-"),
                _layout(layouts[str(mv.version)]),
                _f(figures, "cv_score", ".4f"),
                _f(figures, "balanced_accuracy", ".3f"),
                _f(figures, "latency_p95_ms", ".0f"),
                _f(figures, "false_alarms_per_min", ".2f"),
                gates,
                tags.get("experiment", "-"),
                ", ".join(sorted(by_version.get(str(mv.version), []))),
            )
        console = Console()
        console.print(table)
        if len({v for v in layouts.values() if v}) > 1:
            console.print(
                "layout: channels/features each version takes; they differ here, so a version only fits "
                "a sensor and dataset of its own layout",
                markup=False,
                highlight=False,
            )
        if show_history:
            entries = registry.history(client, name)
            if not entries:
                console.print("no promotion to champion recorded yet", markup=False)
            for e in entries:
                before = f"version {e['previous']}" if e.get("previous") else "none"
                where = "".join(
                    [f" in run {e['run_id']}" if e.get("run_id") else "", f" of experiment {e['experiment']}" if e.get("experiment") else ""]
                )
                console.print(
                    f"{e['at']}  version {e['version']} ({e.get('library') or '?'}) champion, was {before}; "
                    f"by {e['by']}{where}: {e['reason']}",
                    markup=False,
                    highlight=False,
                )
            current = registry.alias_version(client, name, registry.CHAMPION)
            if current is not None and (not entries or entries[-1]["version"] != current):
                console.print(
                    f"champion is version {current}, set outside contactguard (e.g. in the MLflow UI); "
                    "no reason was recorded",
                    markup=False,
                )

    @app.command("promote")
    def promote(
        version: Annotated[str, typer.Argument(help="the model version to promote ('contactguard models' lists them)")],
        alias: Annotated[str, typer.Option(help="the alias to point at it")] = "champion",
        reason: Annotated[str, typer.Option(help="why, recorded in the history")] = "promoted by hand",
        force: Annotated[bool, typer.Option(help="promote to champion even though it failed the gates")] = False,
        name: Annotated[str | None, typer.Option(help="registered model (default: mlflow.registered_model)")] = None,
    ) -> None:
        """Point an alias (default champion) at VERSION; the change and the previous champion are recorded."""
        from contactguard.tracking import registry

        client, name, _ = _client_and_name(name)
        mv = registry.get_version(client, name, version)
        tags = dict(mv.tags or {})
        if alias == registry.CHAMPION and tags.get("gates_passed") == "false" and not force:
            raise RegistryError(
                f"version {mv.version} of {name!r} failed the gates ({registry.gate_failures(client, mv)}); "
                "pass --force to make it champion anyway"
            )
        promo = registry.promote(client, name, mv.version, alias, reason=reason, by=f"manual ({getpass.getuser()})")
        if not promo.changed:
            typer.echo(f"version {promo.version} already is {alias} of {name}")
            return
        was = f"version {promo.previous}" if promo.previous else "unset"
        typer.echo(f"{alias} of {name} is now version {promo.version} ({tags.get('library', '?')}); was {was}")
