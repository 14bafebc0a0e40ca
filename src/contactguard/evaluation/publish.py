"""Register every evaluated model and decide the aliases.

Every trained model becomes a version of one registered model, tagged with
its cross-validated score, its out-of-fold and its unseen figures. The
winner (best CV score among the libraries that pass the gates out of fold,
``evaluation.selection``) gets ``champion`` when it passes the gates on the
unseen sessions, else ``candidate``; a failing winner never displaces the
champion.
"""

from __future__ import annotations

import datetime as dt
import re
from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from contactguard.evaluation.intervals import HEADLINE, with_interval
from contactguard.evaluation.report import Decision, LibraryResult
from contactguard.tracking import registry
from contactguard.tracking.runs import flatten, git_commit, stage_run

if TYPE_CHECKING:
    from mlflow import MlflowClient

    from contactguard.tracking.config import MlflowConfig
    from contactguard.artifact import ModelArtifact

# the unseen and out-of-fold figures every version carries as tags (overall;
# events against ground truth where recorded); HEADLINE ones hold "value [lo, hi]"
TAGGED = (
    "balanced_accuracy",
    "accuracy",
    "f1",
    "roc_auc",
    "pr_auc",
    "brier",
    "latency_median_ms",
    "latency_p95_ms",
    "missed_share",
    "false_alarms_per_min",
)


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


def _tag(block: dict[str, Any], key: str) -> Any:
    """A headline figure as ``"value [lo, hi]"`` (one tag, its 95 % interval beside it)."""
    return with_interval(block, key, ".4g") if key in HEADLINE else block[key]


def version_tags(r: LibraryResult, commit: str | None) -> dict[str, Any]:
    overall = r.evaluation.metrics["overall"]
    tags: dict[str, Any] = {
        "cv_score": r.cv.mean,
        "cv_select_by": r.cv.select_by,
        "git_commit": commit or "unknown",
        "fit_time_s": r.fit_time_s if r.fit_time_s is not None else "unknown",
        "thresholds": r.evaluation.thresholds.to_dict(),
        "gates_passed": "true" if not r.failures else "false",
        "gate_failures": "; ".join(r.failures) or "none",
        "cv_gates_passed": "true" if not r.cv_failures else "false",
        "cv_gate_failures": "; ".join(r.cv_failures) or "none",
        "evaluated_at": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
    }
    for key in TAGGED:
        if key in overall:
            tags[f"unseen.{key}"] = _tag(overall, key)
    oof = (r.metadata.get("cv") or {}).get("out_of_fold") or {}
    for key in TAGGED:
        if key in oof:
            tags[f"out_of_fold.{key}"] = _tag(oof, key)
    for kind, block in r.evaluation.metrics["by_kind"].items():
        if "balanced_accuracy" in block:
            tags[metric_key(f"unseen.{kind}.balanced_accuracy")] = _tag(block, "balanced_accuracy")
    return tags


def register_results(
    mlflow_cfg: MlflowConfig,
    client: MlflowClient,
    results: list[LibraryResult],
    models: dict[str, ModelArtifact],
    unseen: pd.DataFrame,
) -> None:
    """One nested run per library (its unseen metrics, its logged model) and one
    registry version; sets ``result.version``. Call inside the stage's run."""
    import mlflow

    commit = git_commit()
    for r in results:
        model = models[r.library]
        example = unseen[model.feature_columns].head(5).to_numpy(dtype=np.float32)
        with stage_run(mlflow_cfg, "evaluate", run_name=f"evaluate-{r.library}", nested=True, tags={"library": r.library}):
            mlflow.log_metrics(numeric_metrics(r.evaluation.metrics) | {"cv_score": r.cv.mean})
            reg = registry.register_trained(client, mlflow_cfg.registered_model, model, example, version_tags(r, commit))
        r.version, r.reused = reg.version, reg.reused


def decide(client: MlflowClient, name: str, results: list[LibraryResult], winner: str) -> Decision:
    """Give the winner its alias and record why (see :mod:`contactguard.tracking.registry`)."""
    w = next(r for r in results if r.library == winner)
    assert w.version is not None, "register_results first"
    if not w.failures:
        promo = registry.promote(
            client,
            name,
            w.version,
            registry.CHAMPION,
            reason=(
                f"best cross-validated score ({w.cv.select_by} {w.cv.mean:.4f})"
                + (" of the libraries that pass the gates out of fold" if not w.cv_failures else "")
                + " and passed every gate"
            ),
            by="evaluate stage",
        )
        cleared = {}
        held = registry.clear_alias(client, name, registry.CANDIDATE)
        if held is not None:
            cleared[registry.CANDIDATE] = held
        return Decision(name, winner, w.version, registry.CHAMPION, [], w.version, winner, promo.previous, promo.changed, cleared)
    registry.promote(
        client, name, w.version, registry.CANDIDATE, reason="best CV score, failed a gate", by="evaluate stage"
    )
    champion = registry.alias_version(client, name, registry.CHAMPION)
    library = None
    if champion is not None:
        library = (registry.get_version(client, name, champion).tags or {}).get("library")
    return Decision(name, winner, w.version, registry.CANDIDATE, list(w.failures), champion, library, champion, False)
