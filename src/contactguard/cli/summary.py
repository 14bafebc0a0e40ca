"""``contactguard summary``: the per-library table ``make run`` prints at the end."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

import typer

from contactguard import paths
from contactguard.errors import ContactguardError
from contactguard.io import read_json


def _read_json(path: Path) -> dict[str, Any]:
    data = read_json(path, ContactguardError, "rerun 'dvc repro evaluate'")
    if not isinstance(data, dict):
        raise ContactguardError(f"{path}: expected a JSON object; rerun 'dvc repro evaluate'")
    return data


def _fmt(x: Any, fmt: str) -> str:
    if not isinstance(x, (int, float)) or not math.isfinite(x):
        return "-"
    return format(x, fmt)


def summary_table(metrics: dict[str, Any], promotion: dict[str, Any] | None) -> Any:
    """A Rich table of the libraries in ``metrics`` (reports/metrics.json), 80 columns wide."""
    from contactguard.console import compact_table

    select_by = (promotion or {}).get("select_by") or "cross-validated"
    table = compact_table(
        f"Unseen sessions against vision labels; CV = {select_by} cross-validation score",
        (
            ("library", False),
            ("ver", True),
            ("CV", True),
            ("bal.acc", True),
            ("latency ms\nmed/p95", True),
            ("missed", True),
            ("FA/min", True),
            ("fit s", True),
            ("gates", False),
            ("alias", False),
        ),
    )
    for lib, m in libraries(metrics).items():
        o = m["overall"]
        if m.get("champion"):
            alias = "[bold green]champion[/]"
        elif m.get("winner"):
            alias = "[yellow]candidate[/]"
        else:
            alias = ""
        table.add_row(
            lib,
            _fmt(m.get("version"), ".0f"),
            _fmt(m.get("cv_score"), ".4f"),
            _fmt(o.get("balanced_accuracy"), ".3f"),
            f"{_fmt(o.get('latency_median_ms'), '.0f')}/{_fmt(o.get('latency_p95_ms'), '.0f')}",
            _fmt(o.get("missed_share"), ".1%"),
            _fmt(o.get("false_alarms_per_min"), ".2f"),
            _fmt(m.get("fit_time_s"), ".1f"),
            "pass" if m.get("gates_passed") else "[red]fail[/]",
            alias,
        )
    return table


def libraries(metrics: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The per-library entries of reports/metrics.json (they carry a CV score)."""
    return {k: v for k, v in metrics.items() if isinstance(v, dict) and "overall" in v and "cv_score" in v}


def register(app: typer.Typer) -> None:
    @app.command("summary")
    def summary(
        metrics_path: Annotated[Path, typer.Option("--metrics", help="the evaluate stage's metrics")] = paths.METRICS,
    ) -> None:
        """Per-library results of the last evaluation and which version is champion."""
        from rich.console import Console

        if not metrics_path.exists():
            raise ContactguardError(
                f"{metrics_path} not found: the pipeline has not been run yet; run 'make run' (or 'dvc repro')"
            )
        metrics = _read_json(metrics_path)
        promotion_path = metrics_path.parent / paths.PROMOTION.name
        promotion = _read_json(promotion_path) if promotion_path.exists() else None
        if not libraries(metrics):
            raise ContactguardError(f"{metrics_path}: holds no library results; rerun 'dvc repro evaluate'")
        console = Console()
        console.print(summary_table(metrics, promotion))
        console.print(
            "latency: from the label's onset (negative: before the camera saw it); "
            "FA/min: false alarms per minute of free motion",
            markup=False,
            highlight=False,
        )
        cv_gates = (promotion or {}).get("cv_gates") or {}
        if cv_gates.get("enabled"):
            oof = {lib: (m.get("out_of_fold") or {}).get("false_alarms_per_min") for lib, m in libraries(metrics).items()}
            eligible = cv_gates.get("eligible") or []
            console.print(
                "out of fold (offline, each placement unseen), FA/min: "
                + ", ".join(f"{lib} {_fmt(v, '.2f')}" for lib, v in oof.items())
                + (f"; may win: {', '.join(eligible)}" if eligible else "; none passes the gates, so the best CV wins"),
                markup=False,
                highlight=False,
            )
        champion = metrics.get("registry", {}).get("champion_version")
        if promotion:
            console.print(promotion.get("message", ""), markup=False, highlight=False)
            for lib, why in (promotion.get("failures_by_library") or {}).items():
                if why and lib != promotion.get("winner"):
                    console.print(f"{lib} fails: {'; '.join(why)}", markup=False, highlight=False)
            console.print(
                f"load it with models:/{promotion['registered_model']}@champion"
                if champion is not None
                else "no version is champion: nothing for the runner to load until one passes the gates "
                "or is promoted ('contactguard promote VERSION')",
                markup=False,
                highlight=False,
            )
