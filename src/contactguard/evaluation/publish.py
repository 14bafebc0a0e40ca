"""Register every evaluated model and decide the aliases.

Every trained model becomes a version of one registered model, tagged with
what a person filters on (library, experiment, git commit, gates passed, role,
layout), its figures with their intervals in its description. The winner
(first by ``evaluate.rank_by`` among the libraries that pass the gates out of
fold, ``evaluation.selection``) gets ``champion`` when it passes the gates on the
unseen sessions, else ``candidate``; a failing winner never displaces the
champion. ``evaluate.promote`` says when the aliases may move at all: a DVC
experiment (``auto``, the default) registers and tags its versions but moves
none.
"""

from __future__ import annotations

import datetime as dt
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from contactguard.evaluation.intervals import flat_bounds, interval, with_interval
from contactguard.evaluation.report import Decision, LibraryResult
from contactguard.evaluation.selection import out_of_fold_figures, rule_reason
from contactguard.tracking import registry
from contactguard.tracking.runs import flatten, git_commit, pipeline_label, stage_run

if TYPE_CHECKING:
    from mlflow import MlflowClient

    from contactguard.tracking.config import MlflowConfig
    from contactguard.artifact import ModelArtifact

# the figures a version's description lists, with their 95 % intervals (overall,
# events against ground truth where recorded)
DESCRIBED = (
    ("balanced_accuracy", "balanced accuracy", ".3f"),
    ("missed_share", "missed share", ".3f"),
    ("false_alarms_per_min", "false alarms / min", ".2f"),
    ("latency_median_ms", "latency median, ms", ".0f"),
    ("latency_p95_ms", "latency p95, ms", ".0f"),
)
WORKSPACE = "workspace"  # the experiment tag of a version a plain dvc repro trained
#: a version's figure tags: "unseen.<key>" and "oof.<key>" of DESCRIBED, each
#: "value [lo, hi]" (its 95 % interval), readable in the registry's version list
FIGURE_TAGS = tuple(f"{where}.{key}" for where in ("unseen", "oof") for key, _, _ in DESCRIBED)


def experiment_name() -> str | None:
    """The DVC experiment running this stage (``dvc exp run`` sets DVC_EXP_NAME), None outside one."""
    return os.environ.get("DVC_EXP_NAME") or None


def metric_key(key: str) -> str:
    """A metric name MLflow accepts (obstacle kinds are user-named)."""
    return re.sub(r"[^\w\-. /]", "_", key)


def numeric_metrics(metrics: dict[str, Any]) -> dict[str, float]:
    """Every finite number of a nested metrics dict; an interval ``[lo, hi]`` becomes ``<key>_lo``, ``<key>_hi``."""
    flat: dict[str, Any] = {}
    for k, v in flatten(metrics).items():
        if isinstance(v, (list, tuple)) and len(v) == 2:
            flat[f"{k}_lo"], flat[f"{k}_hi"] = v
        else:
            flat[k] = v
    return {metric_key(k): float(v) for k, v in flat.items() if isinstance(v, (int, float)) and np.isfinite(v)}


def _figure(block: dict[str, Any], key: str, fmt: str) -> tuple[str, str]:
    v = block.get(key)
    if not isinstance(v, (int, float)) or not np.isfinite(v):
        return "-", ""
    ci = interval(block, key)
    return format(v, fmt), (f"[{format(ci[0], fmt)}, {format(ci[1], fmt)}]" if ci is not None else "")


# what a library's evaluate run logs as metrics (the figures people compare
# across runs, overall on the unseen sessions); every other figure is in its
# metrics.json artifact
LOGGED = (
    "balanced_accuracy",
    "roc_auc",
    "f1",
    "false_alarms_per_min",
    "missed_share",
    "latency_median_ms",
    "latency_p95_ms",
)


def run_metrics(r: LibraryResult) -> dict[str, float]:
    """The few metrics of a library's evaluate run: ``unseen.<key>`` of :data:`LOGGED`, the CV score, the fit time."""
    block = r.evaluation.metrics["overall"]
    overall = numeric_metrics(block)
    out = {f"unseen.{k}": overall[k] for k in LOGGED if k in overall} | {"cv_score": float(r.cv.mean)}
    # each figure's 95 % interval beside it: unseen.<key>_ci95_lo / _hi
    out |= flat_bounds(block, LOGGED, prefix="unseen.")
    fit = r.fit_time_s
    if fit is not None and np.isfinite(fit):
        out["fit_time_s"] = float(fit)
    return out


def log_figures(files: Sequence[Path], library: str | None = None) -> None:
    """Log PNG figures on the active run: as files under ``figures/`` and as
    images (key: the file's stem less ``_<library>``), which the run page's
    "Model metrics" tab shows without opening the artifacts."""
    import matplotlib.image
    import mlflow

    for f in files:
        mlflow.log_artifact(str(f), "figures")
        key = f.stem.removesuffix(f"_{library}") if library else f.stem
        rgb = (matplotlib.image.imread(f)[..., :3] * 255).round().astype(np.uint8)
        mlflow.log_image(rgb, key=key, step=0, synchronous=True)



def input_example(table: pd.DataFrame, model: ModelArtifact, n: int = 5) -> np.ndarray:
    """The first ``n`` rows of ``table`` with every input of ``model.onnx`` present:
    its features, then the regressors' own columns (the cable residuals), so
    that a model logged with it (one trained in another store) is logged with
    an example of its whole input."""
    inputs = table[model.input_columns].to_numpy(dtype=np.float32)
    return inputs[np.isfinite(inputs).all(axis=1)][:n]


def version_tags(r: LibraryResult, commit: str | None, experiment: str | None, evaluate_run: str) -> dict[str, Any]:
    """The tags a person filters on (:data:`registry.VERSION_TAGS`; the registry adds
    library, layout, onnx_sha256 and data_hash), and the headline figures with their
    95 % intervals (:data:`FIGURE_TAGS`: on the unseen sessions and out of fold)."""
    tags = {
        "experiment": experiment or WORKSPACE,
        "git_commit": commit or "unknown",
        "gates_passed": "true" if not r.failures else "false",
        registry.ROLE: "evaluated",  # decide() names the winner's role
        "evaluate_run": evaluate_run,
    }
    oof = (r.metadata.get("cv") or {}).get("out_of_fold") or {}
    for where, block in (("unseen", r.evaluation.metrics["overall"]), ("oof", oof)):
        for key, _, fmt in DESCRIBED:
            text = with_interval(block, key, fmt)
            if text is not None:
                tags[f"{where}.{key}"] = text
    return tags


def version_description(
    r: LibraryResult, model: ModelArtifact, commit: str | None, experiment: str | None, evaluate_run: str
) -> str:
    """The version's description (markdown): where it comes from, its figures on
    the unseen sessions with their 95 % intervals, thresholds, gates."""
    overall = r.evaluation.metrics["overall"]
    oof = (r.metadata.get("cv") or {}).get("out_of_fold") or {}
    vs = "ground truth" if overall.get("events_vs_ground_truth") else "the vision labels"
    th = r.evaluation.thresholds.to_dict()
    lines = [
        f"**{r.library}** ({registry.layout(model)}), trained on offline data `{model.metadata.get('data_hash', 'unknown')}`. "
        f"Last evaluated by run `{evaluate_run}` in experiment `{experiment or WORKSPACE}` at commit "
        f"`{(commit or 'unknown')[:12]}`, {dt.datetime.now(dt.UTC).isoformat(timespec='seconds')}; "
        "where it was trained: tags `experiment`, `git_commit` and History below.",
        "",
        f"| figure (events against {vs}) | unseen | 95 % | out of fold |",
        "| --- | --- | --- | --- |",
    ]
    for key, label, fmt in DESCRIBED:
        v, ci = _figure(overall, key, fmt)
        o, _ = _figure(oof, key, fmt)
        lines.append(f"| {label} | {v} | {ci} | {o} |")
    lines += [
        "",
        f"CV ({r.cv.select_by}) {r.cv.mean:.4f}; fit {r.fit_time_s if r.fit_time_s is not None else float('nan'):.2f} s in tuning; "
        f"hysteresis on {th.get('on')} off {th.get('off')} hold {th.get('min_hold_s')} s.",
        "Gates on the unseen sessions: " + ("passed." if not r.failures else f"failed: {'; '.join(r.failures)}."),
        "Gates out of fold: " + ("passed." if not r.cv_failures else f"failed: {'; '.join(r.cv_failures)}."),
    ]
    return "\n".join(lines)


def register_results(
    mlflow_cfg: MlflowConfig,
    client: MlflowClient,
    results: list[LibraryResult],
    models: dict[str, ModelArtifact],
    unseen: pd.DataFrame,
    figures: Mapping[str, Sequence[Path]] | None = None,
) -> None:
    """One nested run per library and one registry version, linked to the train
    run that logged the model where that run is in this store; sets
    ``result.version``. Call inside the stage's run. The run holds the
    library's headline unseen metrics (:func:`run_metrics`), every figure in
    ``metrics.json``, its ``figures[library]``."""
    import mlflow

    figures = figures or {}
    commit = git_commit()
    experiment = experiment_name()
    experiment_ids = [mlflow.active_run().info.experiment_id] if mlflow.active_run() else []
    pipeline = pipeline_label(commit)
    for r in results:
        model = models[r.library]
        example = input_example(unseen, model)
        with stage_run(
            mlflow_cfg, "evaluate", run_name=f"evaluate-{r.library} · {pipeline}", nested=True, tags={"library": r.library, "run_kind": "library"}
        ) as run:
            run_id = run.info.run_id
            mlflow.log_metrics(run_metrics(r))
            mlflow.log_dict(r.evaluation.metrics, "metrics.json")
            log_figures(figures.get(r.library, ()), r.library)
            mlflow.set_tags({"gates_passed": str(not r.failures).lower(), "gate_failures": "; ".join(r.failures) or "none"})
            reg = registry.register_trained(
                client, mlflow_cfg.registered_model, model, example,
                version_tags(r, commit, experiment, run_id),
                description=version_description(r, model, commit, experiment, run_id),
                experiment_ids=experiment_ids,
            )
            mlflow.set_tag("registered_version", reg.version)
        r.version, r.reused = reg.version, reg.reused


def moves_aliases(policy: str, experiment: str | None) -> bool:
    """Whether this evaluation may move champion/candidate (``evaluate.promote``)."""
    return policy == "always" or (policy == "auto" and experiment is None)


def decide(
    client: MlflowClient,
    name: str,
    results: list[LibraryResult],
    winner: str,
    policy: str = "auto",
    experiment: str | None = None,
    run_id: str | None = None,
    rank_by: Sequence[str] = ("cv",),
) -> Decision:
    """Give the winner its alias and record why (see :mod:`contactguard.tracking.registry`);
    ``policy`` is ``evaluate.promote``, ``experiment`` the DVC experiment (None in the workspace),
    ``rank_by`` the rule that chose the winner (``evaluate.rank_by``)."""
    w = next(r for r in results if r.library == winner)
    assert w.version is not None, "register_results first"
    by = "evaluate stage"
    if not moves_aliases(policy, experiment):
        held_aliases = registry.aliases(client, name)
        champion = held_aliases.get(registry.CHAMPION)
        library = (registry.get_version(client, name, champion).tags or {}).get("library") if champion else None
        if w.version not in held_aliases.values():  # an alias's version keeps its role
            client.set_model_version_tag(name, w.version, registry.ROLE, "winner")
        held = f"experiment {experiment} with evaluate.promote={policy}" if experiment else f"evaluate.promote={policy}"
        return Decision(name, winner, w.version, "none", list(w.failures), champion, library, champion, False, held=held)
    if not w.failures:
        promo = registry.promote(
            client,
            name,
            w.version,
            registry.CHAMPION,
            reason=(
                (
                    rule_reason(rank_by, w.cv, out_of_fold_figures(w.metadata)) + " of the libraries that pass the gates out of fold"
                    if not w.cv_failures
                    else rule_reason(("cv",), w.cv, {})
                )
                + " and passed every gate"
            ),
            by=by,
            run_id=run_id,
            experiment=experiment or WORKSPACE,
        )
        if not promo.changed:  # reused version: its role tag was just reset by the registration
            client.set_model_version_tag(name, w.version, registry.ROLE, registry.CHAMPION)
        cleared = {}
        held = registry.clear_alias(client, name, registry.CANDIDATE)
        if held is not None:
            cleared[registry.CANDIDATE] = held
        return Decision(name, winner, w.version, registry.CHAMPION, [], w.version, winner, promo.previous, promo.changed, cleared)
    registry.promote(
        client, name, w.version, registry.CANDIDATE, reason="the winner, failed a gate", by=by, run_id=run_id,
        experiment=experiment or WORKSPACE,
    )
    client.set_model_version_tag(name, w.version, registry.ROLE, registry.CANDIDATE)
    champion = registry.alias_version(client, name, registry.CHAMPION)
    library = None
    if champion is not None:
        library = (registry.get_version(client, name, champion).tags or {}).get("library")
        client.set_model_version_tag(name, champion, registry.ROLE, registry.CHAMPION)
    return Decision(name, winner, w.version, registry.CANDIDATE, list(w.failures), champion, library, champion, False)
