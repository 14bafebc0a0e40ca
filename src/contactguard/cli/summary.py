"""``contactguard summary``: the per-library table ``make run`` prints at the end.

The figures are the last evaluation's (``reports/metrics.json``); which version
holds ``champion`` and ``candidate``, and which versions passed the gates, are
read from the live registry, so a ``contactguard promote`` shows at once."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import typer

from contactguard import paths
from contactguard.errors import ContactguardError
from contactguard.evaluation.intervals import interval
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


def _ci(block: dict[str, Any], key: str, fmt: str) -> str:
    """``[lo,hi]`` of the figure's 95 % interval, or ``-`` where none was measured."""
    ci = interval(block, key)
    if ci is None:
        return "-"
    lo, hi = (format(v, fmt) for v in ci)
    if key == "balanced_accuracy":
        lo, hi = lo.removeprefix("0"), hi.removeprefix("0")  # ".95": the column stays narrow
    if fmt.endswith("%"):
        lo = lo.removesuffix("%")  # one % sign for both ends keeps the column narrow
    return f"[{lo},{hi}]"


def _bracket(block: dict[str, Any], key: str) -> str:
    """`` [lo,hi]`` where the figure has an interval, else nothing."""
    return f" {_ci(block, key, '.2f')}" if interval(block, key) is not None else ""


def _with_ci(block: dict[str, Any], key: str, fmt: str, ci_fmt: str | None = None) -> str:
    """The value over its interval (two lines, so the table stays 80 columns wide)."""
    return f"{_fmt(block.get(key), fmt)}\n{_ci(block, key, ci_fmt or fmt)}"


@dataclass
class Live:
    """What the registry says now: aliases per version, and each version's tags."""

    name: str
    where: str
    aliases: dict[str, str] = field(default_factory=dict)  # alias -> version
    tags: dict[str, dict[str, str]] = field(default_factory=dict)  # version -> tags

    def aliases_of(self, version: Any) -> list[str]:
        return sorted(a for a, v in self.aliases.items() if v == _version(version))

    @property
    def champion(self) -> str | None:
        return self.aliases.get("champion")


def _version(v: Any) -> str | None:
    if isinstance(v, (int, float)) and math.isfinite(v):
        return str(int(v))
    return None


def read_live(name: str | None = None) -> Live | None:
    """The registry's aliases and version tags; None when it holds no version yet."""
    from contactguard.config import load_params
    from contactguard.errors import RegistryError
    from contactguard.tracking import registry

    cfg = load_params().mlflow
    uri = cfg.resolved_tracking_uri()
    name = name or cfg.registered_model
    if uri.startswith("sqlite:///") and not Path(uri.removeprefix("sqlite:///")).exists():
        return None
    client = registry.connect(uri)
    try:
        live = Live(name, uri, registry.aliases(client, name))
        versions = registry.list_versions(client, name)
    except RegistryError as err:
        if "not found" in str(err):
            return None
        raise
    if not versions:
        return None
    live.tags = {str(mv.version): dict(mv.tags or {}) for mv in versions}
    return live


def summary_table(metrics: dict[str, Any], promotion: dict[str, Any] | None, live: Live | None = None) -> Any:
    """A Rich table of the libraries in ``metrics`` (reports/metrics.json), 80
    columns wide: each headline value over its 95 % interval (latency: the p95's)."""
    from contactguard.console import compact_table

    select_by = (promotion or {}).get("select_by") or "cross-validated"
    table = compact_table(
        f"Unseen sessions, 95 % interval under each value; CV = {select_by} cross-validation score",
        (
            ("library", False),
            ("ver", True),
            ("CV", True),
            ("bal.acc", True),
            ("latency ms\nmed/p95", True),
            ("missed", True),
            ("FA/min", True),
            ("gates", False),
            ("alias", False),
        ),
    )
    for lib, m in libraries(metrics).items():
        o = m["overall"]
        held = live.aliases_of(m.get("version")) if live is not None else []
        alias = ", ".join(
            {"champion": "[bold green]champion[/]", "candidate": "[yellow]candidate[/]"}.get(a, a) for a in held
        )
        table.add_row(
            lib,
            _fmt(m.get("version"), ".0f"),
            _fmt(m.get("cv_score"), ".4f"),
            _with_ci(o, "balanced_accuracy", ".3f", ".2f"),
            f"{_fmt(o.get('latency_median_ms'), '.0f')}/{_fmt(o.get('latency_p95_ms'), '.0f')}\n"
            + _ci(o, "latency_p95_ms", ".0f"),
            _with_ci(o, "missed_share", ".1%", ".0%"),
            _with_ci(o, "false_alarms_per_min", ".2f", ".1f"),
            "pass" if m.get("gates_passed") else "[red]fail[/]",
            alias,
        )
    return table


def summary_notes(metrics: dict[str, Any]) -> str:
    """What the table's figures are measured against, and how far to trust them."""
    libs = libraries(metrics)
    first = next(iter(libs.values()))["overall"] if libs else {}
    reference = "ground truth" if first.get("events_vs_ground_truth") else "the vision label"
    notes = [
        f"latency: from the contact's onset in {reference} (negative: the alarm came first), "
        "interval of the p95; "
        "FA/min: false alarms per minute of free motion",
        "95 % intervals: missed Wilson, FA/min exact Poisson, latency bootstrap over "
        "events, bal.acc bootstrap over sessions",
    ]
    for lib, m in libs.items():
        o = m["overall"]
        if m.get("winner") and o.get("detection_force_median_n") is not None:
            notes.append(
                f"force at the alarm ({lib}): median {_with_ci(o, 'detection_force_median_n', '.3f', '.3f').replace(chr(10), ' ')} N, "
                f"p90 {_fmt(o.get('detection_force_p90_n'), '.3f')} N: how hard the CM pressed when it sounded"
            )
    n_sessions = first.get("n_sessions")
    if isinstance(n_sessions, (int, float)) and n_sessions < 10:
        notes.append(f"only {n_sessions:.0f} unseen sessions: the balanced-accuracy interval is rough")
    return "\n".join(notes)


def libraries(metrics: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """The per-library entries of reports/metrics.json (they carry a CV score)."""
    return {k: v for k, v in metrics.items() if isinstance(v, dict) and "overall" in v and "cv_score" in v}


def register(app: typer.Typer) -> None:
    @app.command("summary")
    def summary(
        metrics_path: Annotated[Path, typer.Option("--metrics", help="the evaluate stage's metrics")] = paths.METRICS,
    ) -> None:
        """Per-library results of the last evaluation, which version is champion now, and what to do next."""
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
        live = read_live()
        console = Console()
        console.print(summary_table(metrics, promotion, live))
        console.print(summary_notes(metrics), markup=False, highlight=False)
        cv_gates = (promotion or {}).get("cv_gates") or {}
        if cv_gates.get("enabled"):
            oof = {lib: m.get("out_of_fold") or {} for lib, m in libraries(metrics).items()}
            eligible = cv_gates.get("eligible") or []
            console.print(
                "out of fold (offline, each placement unseen), FA/min: "
                + ", ".join(f"{lib} {_fmt(o.get('false_alarms_per_min'), '.2f')}{_bracket(o, 'false_alarms_per_min')}" for lib, o in oof.items())
                + "; p95 latency against the vision labels (ms): "
                + ", ".join(f"{lib} {_fmt(o.get('latency_p95_ms_vision'), '.0f')}" for lib, o in oof.items())
                + (f"; may win: {', '.join(eligible)}" if eligible else "; none passes the gates, so the best CV wins"),
                markup=False,
                highlight=False,
            )
        if promotion:
            console.print(f"at the last evaluation: {promotion.get('message', '')}", markup=False, highlight=False)
            for lib, why in (promotion.get("failures_by_library") or {}).items():
                if why and lib != promotion.get("winner"):
                    console.print(f"{lib} fails: {'; '.join(why)}", markup=False, highlight=False)
        for line in registry_lines(metrics, live):  # one line each, however wide: the terminal wraps it
            console.print(line, markup=False, highlight=False, soft_wrap=True)


def registry_lines(metrics: dict[str, Any], live: Live | None) -> list[str]:
    """Which version is champion now, and the last line: what to do next."""
    if live is None:
        return [
            "the registry holds no model version yet (mlflow.db missing or empty): run 'make run' "
            "(or 'dvc repro') so the evaluate stage registers the trained models"
        ]
    libs = libraries(metrics)
    ours = {_version(m.get("version")): lib for lib, m in libs.items()}
    lines = []
    champion = live.champion
    if champion is not None:
        tags = live.tags.get(champion, {})
        origin = ", ".join(
            x for x in (
                tags.get("library"),
                f"experiment {tags['experiment']}" if tags.get("experiment") else "",
                f"commit {tags['git_commit'][:8]}" if tags.get("git_commit", "unknown") != "unknown" else "",
            ) if x
        )
        elsewhere = "" if champion in ours else "; not one of the versions above (promoted from another evaluation)"
        lines.append(f"champion is version {champion} ({origin}): models:/{live.name}@champion{elsewhere}")
        lines.append(
            f"next: 'contactguard demo' to hear version {champion} on an unseen session, "
            "'make ui' to browse the runs and versions (http://127.0.0.1:5000)"
        )
        return lines
    passing = sorted(
        (v for v in ours if v is not None and live.tags.get(v, {}).get("gates_passed") == "true"),
        key=lambda v: -float(libs[ours[v]].get("cv_score", 0.0)),
    )
    if passing:
        best = passing[0]
        listed = ", ".join(f"{v} ({ours[v]})" for v in passing)
        lines.append(
            f"next: no version is champion; {'versions' if len(passing) > 1 else 'version'} {listed} "
            f"{'pass' if len(passing) > 1 else 'passes'} the gates: 'contactguard promote {best}' "
            "(best CV first), then 'contactguard demo'; 'make ui' to compare them"
        )
    else:
        lines.append(
            "next: no version is champion and none of these passes the gates; 'make ui' to see why, "
            "'contactguard promote VERSION --force' to use one anyway, then 'contactguard demo'"
        )
    return lines
