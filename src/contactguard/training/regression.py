"""Location and force regressors trained beside a library's collision classifier.

Which samples: the offline samples the camera labels a contact (``label`` 1)
whose target is labelled: the location regressor learns the vision label's
arc length (``label_s_mm``: what a lab has, never the simulator's truth), the
force regressor the recording's force topic (``gt_force_n``; no force label in
the dataset, no force model). Which configuration: by the out-of-fold
error (``model.regression.select_by``, ``select_rule``: the simplest within
one standard error of the smallest) of a small grid (and each target's
baseline alone), by GroupKFold over
placements on a seeded subset of at most ``max_rows`` contact rows (the force
regressor fits the force's square root, ``model.regression.force_transform``,
its errors measured on the force itself; the location regressor's trees
correct a smooth baseline of the cable residuals' profile,
``model.regression.location_baseline``, and its output is clipped to the
span of the labels it was fitted on, ``model.regression.location_clip``; the force regressor's that profile's
baseline times a power of the residuals' magnitude,
``model.regression.force_baseline``, ``learners.baseline``). Before the rule,
``model.regression.transfer_check`` drops every configuration with trees that,
fitted on all but one kind of offline contact (obstacle placements, the
stylus) and scored on that kind, errs more than the baseline alone for some
kind: grouped folds hold places out, never a kind, and trees they kept were
worse on new materials than their baseline alone (docs/training.md). Then one
fit on at most ``fit_max_rows`` of them, exported to ONNX and checked against the native
model (``learners.regressor.check_parity``). The exports join the
classifier's ``model.onnx`` (``merge_outputs``) in ``fit.fit_model``.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from contactguard.errors import ModelError
from contactguard.evaluation.evaluate import session_kind
from contactguard.learners.regressor import PARITY_ATOL, Regressor, check_parity, onnx_values
from contactguard.learners.base import Knobs
from contactguard.learners.baseline import ProfileBaseline, residual_columns
from contactguard.learners.config import RegressionConfig
from contactguard.tuning.data import OfflineData, sample_rows

#: target name -> (dataset column, unit); the ONNX output carries the target name
TARGETS = {"location": ("label_s_mm", "mm"), "force": ("gt_force_n", "N")}


@dataclass
class FittedTarget:
    name: str
    onnx: Any
    info: dict[str, Any]  # written into metadata.json: nothing that changes from run to run
    seconds: dict[str, float]  # this run's timings (MLflow and the return value only)


def error_stats(err: np.ndarray) -> dict[str, float | int | None]:
    a = np.abs(np.asarray(err, np.float64))
    if a.size == 0:
        return {"n": 0, "mean_abs": None, "median_abs": None, "p90_abs": None}
    return {"n": int(a.size), "mean_abs": float(a.mean()), "median_abs": float(np.median(a)), "p90_abs": float(np.quantile(a, 0.9))}


def target_rows(data: OfflineData, column: str) -> np.ndarray:
    """Rows the camera calls a contact whose ``column`` is labelled (finite),
    with every regressor input present (a sample without a motor state has none)."""
    if not data.targets or column not in data.targets:
        return np.empty(0, np.int64)
    y = data.targets[column]
    inputs = np.isfinite(data.X_regressor).all(axis=1) if data.X_regressor is not None else True
    return np.nonzero((data.y == 1) & np.isfinite(y) & inputs)[0]


def grid(cfg: RegressionConfig) -> list[Knobs]:
    return [
        Knobs(n_estimators=n, max_depth=d, learning_rate=lr)
        for n, d, lr in itertools.product(cfg.n_estimators, cfg.max_depth, cfg.learning_rate)
    ]


def transform_of(name: str, cfg: RegressionConfig) -> str:
    """The target transform of the ``name`` regressor (``learners.regressor.TRANSFORMS``)."""
    return cfg.force_transform if name == "force" else "none"


def baseline_of(name: str, columns: list[str], cfg: RegressionConfig) -> tuple[ProfileBaseline | None, dict[str, Any]]:
    """The ``name`` regressor's baseline on inputs named ``columns``, and what
    metadata.json says of it (why none, where none)."""
    if (cfg.location_baseline if name == "location" else cfg.force_baseline) == "none":
        return None, {"kind": "none"}
    at = residual_columns(columns)
    if at is None:
        return None, {"kind": "none", "why": "the inputs have no cable residuals (align.features.actuation_signals: cable_residual)"}
    if name == "location":
        baseline = ProfileBaseline(at, cfg.baseline_degree, cfg.baseline_alpha, weight=cfg.baseline_weight)
    else:  # in the units the trees fit: a force's square root grows as the magnitude's
        baseline = ProfileBaseline(at, cfg.force_baseline_degree, cfg.baseline_alpha, power=0.5 if transform_of(name, cfg) == "sqrt" else 1.0)
    return baseline, baseline.to_dict() | {"reads": [columns[i] for i in at]}


def _splits(groups: np.ndarray, cfg: RegressionConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    from sklearn.model_selection import GroupKFold, LeaveOneGroupOut

    n_groups = len(np.unique(groups))
    splitter = LeaveOneGroupOut() if cfg.group_folds == 0 or cfg.group_folds >= n_groups else GroupKFold(n_splits=cfg.group_folds)
    return list(splitter.split(groups, groups, groups))


def fold_of(groups: np.ndarray, cfg: RegressionConfig) -> np.ndarray:
    """The fold each row is predicted in by :func:`out_of_fold` (int, (n,))."""
    fold = np.empty(len(groups), np.int64)
    for k, (_, te) in enumerate(_splits(groups, cfg)):
        fold[te] = k
    return fold


def out_of_fold(
    library: str, knobs: Knobs, X: np.ndarray, y: np.ndarray, groups: np.ndarray, cfg: RegressionConfig, seed: int, n_threads: int,
    transform: str = "none", baseline: ProfileBaseline | None = None, trees: bool = True, clip: bool = False,
) -> np.ndarray:
    """Each row's prediction from a regressor that did not see its placement."""
    pred = np.full(len(y), np.nan)
    for tr, te in _splits(groups, cfg):
        reg = Regressor(library, knobs, seed=seed, n_threads=n_threads, transform=transform, baseline=baseline, trees=trees, clip=clip)
        pred[te] = reg.fit(X[tr], y[tr]).predict(X[te])
    return pred


def kind_splits(groups: np.ndarray) -> dict[str, np.ndarray]:
    """Each kind of offline contact (:func:`session_kind` of the placement) ->
    the rows of that kind; empty where there are fewer than two kinds, or where
    every placement is its own kind (the grouped folds already hold each out)."""
    kinds = np.asarray([session_kind(g) for g in groups])
    names = np.unique(kinds)
    if len(names) < 2 or len(names) == len(np.unique(groups)):
        return {}
    return {str(k): np.flatnonzero(kinds == k) for k in names}


def across_kinds(
    library: str, knobs: Knobs, X: np.ndarray, y: np.ndarray, kinds: dict[str, np.ndarray], cfg: RegressionConfig, seed: int,
    n_threads: int, transform: str = "none", baseline: ProfileBaseline | None = None, trees: bool = True, clip: bool = False,
) -> dict[str, float | None]:
    """Per kind: the ``select_by`` error on its rows of a regressor fitted on
    every other kind's."""
    out: dict[str, float | None] = {}
    for kind, te in kinds.items():
        tr = np.setdiff1d(np.arange(len(y)), te)
        reg = Regressor(library, knobs, seed=seed, n_threads=n_threads, transform=transform, baseline=baseline, trees=trees, clip=clip)
        out[kind] = error_stats(reg.fit(X[tr], y[tr]).predict(X[te]) - y[te])[cfg.select_by]
    return out


def transfers(row: dict[str, Any], alone: dict[str, Any]) -> bool:
    """Whether search row ``row`` errs no more than the baseline alone's row
    ``alone`` on every kind it was scored on by :func:`across_kinds`."""
    mine, ref = row.get("across_kinds") or {}, alone.get("across_kinds") or {}
    return all(
        mine.get(k) is not None and np.isfinite(mine[k]) and (v is None or mine[k] <= v) for k, v in ref.items()
    )


def choose(search: list[dict[str, Any]], cfg: RegressionConfig) -> dict[str, Any]:
    """The search row ``cfg.select_rule`` picks among those that carry across
    kinds (``transfers`` not False; :func:`transfers`): the smallest
    ``select_by`` error (``min``), or the simplest row (by ``complexity``, the
    search's order among equals) whose per-fold errors exceed the smallest
    one's by at most one standard error of the paired fold differences (``one_se``)."""
    def finite(r: dict[str, Any]) -> bool:
        v = r["out_of_fold"][cfg.select_by]
        return v is not None and bool(np.isfinite(v)) and bool(np.isfinite(np.asarray(r["folds"], np.float64)).all())

    rows = [r for r in search if finite(r) and r.get("transfers", True) is not False]
    if not rows:
        raise ModelError(f"no regressor configuration has a finite out-of-fold {cfg.select_by}: {[r['label'] for r in search]}; check the labels and inputs")
    best = min(rows, key=lambda r: r["out_of_fold"][cfg.select_by])
    if cfg.select_rule == "min":
        return best
    ref = np.asarray(best["folds"], np.float64)
    # the best row's own differences are all 0, so some row always qualifies
    return next(r for r in sorted(rows, key=lambda r: r["complexity"]) if _within_one_se(np.asarray(r["folds"], np.float64) - ref))


def _within_one_se(d: np.ndarray) -> bool:
    """Whether paired fold differences ``d`` average at most one standard error of theirs."""
    se = float(d.std(ddof=1) / np.sqrt(len(d))) if len(d) > 1 else 0.0
    return bool(d.mean() <= se)


def fit_target(library: str, name: str, data: OfflineData, cfg: RegressionConfig, seed: int, n_threads: int) -> FittedTarget | None:
    """Search, fit and export the ``name`` regressor; None when the data has no such label
    or its contact samples come from fewer than two placements."""
    column, unit = TARGETS[name]
    rows = target_rows(data, column)
    if rows.size < 10 or len(np.unique(data.groups[rows])) < 2:
        return None
    X, y, groups = data.X_targets[rows], data.targets[column][rows], data.groups[rows]  # type: ignore[index]
    sub = sample_rows(len(y), cfg.max_rows, seed)
    transform = transform_of(name, cfg)
    clip = name == "location" and cfg.location_clip == "labels"
    baseline, baseline_info = baseline_of(name, data.feature_columns + data.regressor_columns, cfg)
    fold = fold_of(groups[sub], cfg)
    # the transfer check needs the baseline alone to compare with, and two kinds of contact
    kinds = kind_splits(groups[sub]) if cfg.transfer_check == "kinds" and baseline is not None else {}
    # the baseline alone (no trees) first where there is one, then the grid
    candidates: list[Knobs | None] = ([None] if baseline is not None else []) + grid(cfg)
    search = []
    t0 = time.perf_counter()
    for knobs in candidates:
        trees = knobs is not None
        run = knobs if knobs is not None else grid(cfg)[0]  # a baseline alone reads no knobs
        err = out_of_fold(library, run, X[sub], y[sub], groups[sub], cfg, seed, n_threads, transform, baseline, trees, clip) - y[sub]
        row = {
            "params": knobs.to_dict() if knobs is not None else None,
            "label": knobs.label() if knobs is not None else "the baseline alone",
            "complexity": knobs.n_estimators * knobs.max_depth if knobs is not None else 0,
            "out_of_fold": error_stats(err),
            "folds": [error_stats(err[fold == k])[cfg.select_by] for k in range(int(fold.max()) + 1)],
        }
        if kinds:
            row["across_kinds"] = across_kinds(library, run, X[sub], y[sub], kinds, cfg, seed, n_threads, transform, baseline, trees, clip)
            row["transfers"] = True if not trees else transfers(row, search[0])
        search.append(row)
    search_s = time.perf_counter() - t0
    best = choose(search, cfg)
    trees = best["params"] is not None
    knobs = Knobs.from_dict(best["params"]) if trees else grid(cfg)[0]
    fit_rows = sample_rows(len(y), cfg.fit_max_rows, seed + 1)
    t0 = time.perf_counter()
    reg = Regressor(library, knobs, seed=seed, n_threads=n_threads, transform=transform, baseline=baseline, trees=trees, clip=clip)
    reg.fit(X[fit_rows], y[fit_rows])
    fit_s = time.perf_counter() - t0
    model = reg.to_onnx(name)
    max_diff = check_parity(library, name, reg.predict(X), onnx_values(model, X, name))
    info = {
        "output": name,
        "label": column,
        "unit": unit,
        # sqrt: the trees fit the label's square root, the output is max(their sum, 0) ** 2
        "transform": transform,
        # residual_profile_polynomial (power 0: the location's; 0.5: the force's
        # square root's): the trees fit what it leaves (learners.baseline)
        "baseline": baseline_info,
        # the span of the labels the output is clipped to ([min, max], float32 ends); null: unclipped
        "clip": None if reg.span is None else list(reg.span),
        "trained_on": "offline samples the camera labels a contact, with a finite label",
        "n_train": int(len(fit_rows)),
        "n_contact_rows": int(len(y)),
        "inputs": int(X.shape[1]),
        # null: the baseline alone, no trees
        "params": best["params"],
        "native_params": reg.native_params(X.shape[1]),
        "onnx_max_abs_diff": max_diff,
        "onnx_parity_atol": PARITY_ATOL,
        "cv": {
            "folds": "leave one placement out" if cfg.group_folds == 0 else f"GroupKFold({cfg.group_folds}) over placements",
            "rows": int(len(sub)),
            "select_by": cfg.select_by,
            "select_rule": cfg.select_rule,
            "chosen_label": best["label"],
            "chosen": best["out_of_fold"],
            # what the transfer check read (its rows: across_kinds, transfers), or why it did not run
            "transfer_check": _transfer_info(cfg, baseline, kinds, search),
            "grid": search,
        },
    }
    return FittedTarget(name, model, info, {"fit_time_s": fit_s, "search_time_s": search_s})


def _transfer_info(cfg: RegressionConfig, baseline: ProfileBaseline | None, kinds: dict[str, np.ndarray],
                   search: list[dict[str, Any]]) -> dict[str, Any]:
    if cfg.transfer_check == "none":
        return {"rule": "none"}
    if baseline is None:
        return {"rule": cfg.transfer_check, "ran": False, "why": "no baseline alone to compare with"}
    if not kinds:
        return {"rule": cfg.transfer_check, "ran": False, "why": "fewer than two kinds of offline contact, or each placement its own kind"}
    return {
        "rule": cfg.transfer_check, "ran": True, "kinds": {k: int(len(v)) for k, v in kinds.items()},
        "dropped": [r["label"] for r in search if r.get("transfers") is False],
    }


def fit_targets(library: str, data: OfflineData, cfg: RegressionConfig, seed: int, n_threads: int, workers: int = 1) -> list[FittedTarget]:
    """Every target the dataset labels (location, and force where it has a force
    label), ``workers`` targets at a time (threads: the libraries release the
    GIL while building trees; each fit is seeded, so the results do not depend on it)."""
    if not cfg.enabled:
        return []
    from joblib import Parallel, delayed

    force_label = data.spec.get("force_label")
    names = [name for name in TARGETS if name != "force" or force_label]
    fitted = Parallel(n_jobs=min(workers, len(names)) or 1, prefer="threads")(
        delayed(fit_target)(library, name, data, cfg, seed, n_threads) for name in names
    )
    return [f for f in fitted if f is not None]
