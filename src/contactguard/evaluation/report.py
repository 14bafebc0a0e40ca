"""reports/metrics.json (every figure, numbers only), reports/summary_metrics.json
(the few figures people compare: DVC's metrics file), reports/promotion.json (the
registry decision in words) and the model card."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import pandas as pd

from contactguard.evaluation.config import EvaluateConfig
from contactguard.evaluation.evaluate import ModelEvaluation
from contactguard.evaluation.intervals import SUFFIX, with_interval
from contactguard.evaluation.metrics import VISION_SUFFIX, is_event_key
from contactguard.evaluation.selection import CvScore, rule_phrase


@dataclass
class LibraryResult:
    """Everything the stage knows about one library after evaluation and registration."""

    evaluation: ModelEvaluation
    cv: CvScore
    metadata: dict[str, Any]
    failures: list[str]
    version: str | None = None
    reused: bool = False
    cv_failures: list[str] = field(default_factory=list)  # the gates on its out-of-fold figures

    @property
    def library(self) -> str:
        return self.evaluation.library

    @property
    def fit_time_s(self) -> float | None:
        """Seconds one fit of the chosen configuration took in tuning on this machine
        (reports/timings/tune/<library>.json): for MLflow and the winner's tie-break only. A
        timing differs between two runs of the same data, so no report DVC tracks holds it."""
        value = (self.cv.report.get("chosen") or {}).get("fit_time_s")
        if value is None:
            value = self.metadata.get("fit_time_s")
        return float(value) if isinstance(value, (int, float)) else None


@dataclass
class Decision:
    """What the stage did with the registry."""

    registered_model: str
    winner: str
    winner_version: str | None
    alias: str  # "champion", "candidate", or "none" (evaluate.promote kept the aliases where they were)
    failures: list[str]
    champion_version: str | None  # after the decision
    champion_library: str | None
    previous_champion: str | None
    changed: bool
    cleared: dict[str, str] = field(default_factory=dict)  # alias -> version it no longer points at
    held: str | None = None  # why no alias moved (alias "none"): the experiment and evaluate.promote

    @property
    def message(self) -> str:
        head = f"winner {self.winner} (version {self.winner_version})"
        if self.alias == "none":
            kept = (
                f"champion stays version {self.champion_version} ({self.champion_library})"
                if self.champion_version
                else "there is no champion"
            )
            verdict = f"fails: {'; '.join(self.failures)}" if self.failures else "passes every gate"
            fix = f"; make it champion with 'contactguard promote {self.winner_version}'" if not self.failures else ""
            return f"{head} {verdict}; {self.held}, so no alias moved; {kept}{fix}"
        if self.alias == "champion":
            if not self.changed:
                return f"{head} passes every gate and already is champion"
            before = f"version {self.previous_champion}" if self.previous_champion else "no champion"
            return f"{head} passes every gate: champion now (was {before})"
        kept = (
            f"champion stays version {self.champion_version} ({self.champion_library})"
            if self.champion_version
            else "there is no champion"
        )
        return f"{head} is candidate, not champion: {'; '.join(self.failures)}; {kept}"


def _clean(d: dict[str, Any]) -> dict[str, Any]:
    """Drop non-finite numbers (JSON has no NaN) and empty sub-dicts."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, dict):
            sub = _clean(v)
            if sub:
                out[k] = sub
        elif isinstance(v, bool):
            out[k] = int(v)
        elif isinstance(v, (int, float)) and math.isfinite(v):
            out[k] = v
        elif isinstance(v, (list, tuple)) and v and all(isinstance(x, (int, float)) and math.isfinite(x) for x in v):
            out[k] = [float(x) for x in v]  # a 95 % interval [lo, hi]
    return out


def metrics_document(
    results: list[LibraryResult], decision: Decision, label_quality: dict[str, dict] | None
) -> dict[str, Any]:
    """reports/metrics.json: per library (and per obstacle kind) figures, nested
    numbers only (an interval is a ``[lo, hi]`` list beside its figure, ``<figure>_ci95``)."""
    doc: dict[str, Any] = {}
    for r in results:
        entry: dict[str, Any] = {
            "cv_score": r.cv.mean,
            "cv_std": r.cv.std if r.cv.std is not None else math.nan,
            "thresholds": r.evaluation.thresholds.to_dict(),
            "gates_passed": not r.failures,
            "cv_gates_passed": not r.cv_failures,
            "winner": r.library == decision.winner,
            "champion": r.version is not None and r.version == decision.champion_version,
            "version": int(r.version) if r.version else math.nan,
        }
        entry |= r.evaluation.metrics
        oof = (r.metadata.get("cv") or {}).get("out_of_fold")
        if oof:
            entry["out_of_fold"] = oof
        doc[r.library] = entry
    if label_quality is not None:
        doc["vision_labels"] = label_quality
    doc["registry"] = {
        "champion_version": int(decision.champion_version) if decision.champion_version else math.nan,
        "winner_version": int(decision.winner_version) if decision.winner_version else math.nan,
        "winner_is_champion": decision.winner_version is not None and decision.winner_version == decision.champion_version,
    }
    return _clean(doc)


SHORT_NAMES = {"sklearn_gbm": "gbm", "sklearn_hist": "hist", "xgboost": "xgb", "lightgbm": "lgbm"}
"""The libraries' names in reports/summary_metrics.json, short so that ``dvc exp show`` stays narrow."""

SUMMARY_KEYS = {
    "cv": ("cv_score", 4),  # grouped CV score on the offline sessions (the selection rule)
    "bacc": ("overall.balanced_accuracy", 4),  # on the unseen sessions
    "fa_min": ("overall.false_alarms_per_min", 3),
    "missed": ("overall.missed_share", 4),
    "p95_ms": ("overall.latency_p95_ms", 1),
}
"""Short key -> (path in the library's entry of reports/metrics.json, decimals kept)."""

PER_LIBRARY_KEYS = ("bacc",)
"""The figures given for every library; the winner has all of :data:`SUMMARY_KEYS`. Six
figures for four libraries would be 24 columns, and ``dvc exp show`` would no longer fit
a 200-column terminal beside an experiment's name and changed params; every figure of
every library stays in reports/metrics.json (``contactguard summary``)."""


def summary_metrics_document(doc: dict[str, Any], decision: Decision) -> dict[str, Any]:
    """reports/summary_metrics.json, the only DVC metrics file: which library is champion
    (``none``) and which won this run; the winner's figures of :data:`SUMMARY_KEYS`; and
    per library (short name) those of :data:`PER_LIBRARY_KEYS`. Rounded; built from
    :func:`metrics_document`'s output, so both say the same."""

    def figures(entry: dict[str, Any], keys: tuple[str, ...]) -> dict[str, float]:
        row: dict[str, float] = {}
        for key in keys:
            path, decimals = SUMMARY_KEYS[key]
            value: Any = entry
            for part in path.split("."):
                value = value.get(part) if isinstance(value, dict) else None
            if isinstance(value, (int, float)):
                row[key] = round(float(value), decimals)
        return row

    out: dict[str, Any] = {
        "champion": SHORT_NAMES.get(decision.champion_library or "", decision.champion_library or "none"),
        "winner": SHORT_NAMES.get(decision.winner, decision.winner),
    }
    out |= figures(doc.get(decision.winner, {}), tuple(SUMMARY_KEYS))
    for library, entry in doc.items():
        if isinstance(entry, dict) and "cv_score" in entry:  # not vision_labels, registry
            out[SHORT_NAMES.get(library, library)] = figures(entry, PER_LIBRARY_KEYS)
    return out


def promotion_document(decision: Decision, results: list[LibraryResult], cfg: EvaluateConfig) -> dict[str, Any]:
    return {
        "registered_model": decision.registered_model,
        "winner": decision.winner,
        "winner_version": decision.winner_version,
        "select_by": results[0].cv.select_by if results else None,
        # how the winner was ranked among the libraries that pass the gates out of fold
        "rank_by": list(cfg.rank_by) if cfg.cv_gates else ["cv"],
        "alias": decision.alias,
        "gate_failures": decision.failures,
        "champion": {"version": decision.champion_version, "library": decision.champion_library},
        "previous_champion": decision.previous_champion,
        "changed": decision.changed,
        "cleared_aliases": decision.cleared,
        "message": decision.message,
        "versions": {r.library: r.version for r in results},
        "failures_by_library": {r.library: r.failures for r in results},
        "gates": cfg.gates.model_dump(),
        "cv_gates": {
            "enabled": cfg.cv_gates,
            "eligible": [r.library for r in results if not r.cv_failures] if cfg.cv_gates else [r.library for r in results],
            "failures_by_library": {r.library: r.cv_failures for r in results},
        },
    }


# ---------------------------------------------------------------- model card


def _f(x: Any, fmt: str = ".3f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    return format(x, fmt)


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return [_row(header), _row(["---"] * len(header)), *(_row(r) for r in rows)]


FIGURE_COLUMNS = [
    ("balanced_accuracy", "bal. acc.", ".3f"),
    ("accuracy", "acc.", ".3f"),
    ("f1", "F1", ".3f"),
    ("roc_auc", "ROC-AUC", ".3f"),
    ("pr_auc", "PR-AUC", ".3f"),
    ("brier", "Brier", ".3f"),
    ("latency_median_ms", "latency med. (ms)", ".0f"),
    ("latency_p95_ms", "latency p95 (ms)", ".0f"),
    ("missed_share", "missed", ".1%"),
    ("false_alarms_per_min", "false alarms/min", ".2f"),
    ("detection_force_median_n", "force at alarm med. (N)", ".3f"),
    ("n_events", "contacts", ".0f"),
]


def _cell(block: dict[str, Any], key: str, fmt: str) -> str:
    """The figure with its 95 % interval where one was measured."""
    return with_interval(block, key, fmt) or "n/a"


def _figures_table(blocks: dict[str, dict[str, Any]], suffix: str = "") -> list[str]:
    """One row per block; ``suffix`` picks the event figures of another reference (``_vision``)."""

    def key(k: str) -> str:
        return k + suffix if suffix and is_event_key(k) else k

    return _table(
        ["", *(c[1] for c in FIGURE_COLUMNS)],
        [[name, *(_cell_suffixed(b, key(k), fmt) for k, _, fmt in FIGURE_COLUMNS)] for name, b in blocks.items()],
    )


def _cell_suffixed(block: dict[str, Any], key: str, fmt: str) -> str:
    # a suffixed figure keeps its interval under <figure>_ci95<suffix> (metrics.headline_events)
    if key.endswith(VISION_SUFFIX):
        base = key.removesuffix(VISION_SUFFIX)
        value, ci = block.get(key), block.get(base + SUFFIX + VISION_SUFFIX)
        return _cell({base: value, base + SUFFIX: ci} if value is not None else {}, base, fmt)
    return _cell(block, key, fmt)


EVENT_COLUMNS = [
    ("n_events", "contacts", ".0f"),
    ("missed_share", "missed", ".1%"),
    ("false_alarms_per_min", "false alarms/min", ".2f"),
    ("latency_median_ms", "latency med. (ms)", ".0f"),
    ("latency_p95_ms", "latency p95 (ms)", ".0f"),
]


def _events_table(blocks: dict[str, dict[str, Any]], suffix: str = "") -> list[str]:
    return _table(
        ["", *(c[1] for c in EVENT_COLUMNS)],
        [[name, *(_cell_suffixed(b, k + suffix, fmt) for k, _, fmt in EVENT_COLUMNS)] for name, b in blocks.items()],
    )


def _sessions_table(unseen: pd.DataFrame) -> list[str]:
    rows = []
    for kind, g in unseen.groupby("material", sort=True):
        rows.append(
            [
                str(kind),
                str(g["session_id"].nunique()),
                str(g["placement_id"].nunique()) if "placement_id" in g else "n/a",
                str(len(g)),
                _f(float(g["label"].mean()), ".1%"),
                "yes" if (g["gt_contact"] >= 0).any() else "no",
            ]
        )
    return _table(["kind", "sessions", "placements", "samples", "collision share", "ground truth"], rows)


def model_card(
    result: LibraryResult,
    results: list[LibraryResult],
    decision: Decision,
    cfg: EvaluateConfig,
    unseen: pd.DataFrame,
    dataset: dict[str, Any] | None,
    label_quality: dict[str, dict] | None,
) -> str:
    """reports/model_card.md for the winner: data, sensor layout, params,
    metrics, thresholds, the registry decision and the known limits."""
    meta = result.metadata
    ev = result.evaluation
    overall = ev.metrics["overall"]
    status = decision.alias if result.library == decision.winner else "not selected"
    if status == "none":
        status = "winner, not promoted"
    channels = list(meta.get("channel_names") or (dataset or {}).get("channel_names") or [])
    features = list(meta.get("feature_columns", []))
    n_train = f"{meta['n_train']} samples, " if "n_train" in meta else ""
    lines = [
        f"# Model card: {decision.registered_model} version {result.version or 'unregistered'} ({result.library})",
        "",
        f"Status: **{status}**. {decision.message}.",
        "",
        "Generated by the evaluate stage (its MLflow run and the registry version name the git commit); "
        f"load it with `models:/{decision.registered_model}/{result.version}`"
        + (f" or `models:/{decision.registered_model}@champion`." if status == "champion" else "."),
        "",
        "## Intended use",
        "",
        "Detects collisions of a cable-driven planar continuum manipulator with its surroundings from its "
        "FBG strain readings alone (no kinematic model, no obstacle geometry), one sample at a time, for "
        "sonified feedback to the operator. A warning aid, not a safety interlock.",
        "",
        "## Data",
        "",
        f"Trained on the offline sessions ({n_train}data hash `{meta.get('data_hash', 'unknown')}`), labels from the "
        "overhead camera's connected-components algorithm. Evaluated on the unseen sessions below, which "
        "were never used to choose the library, its parameters or its thresholds.",
        "",
        *_sessions_table(unseen),
        "",
        "## Sensor layout and features",
        "",
        f"{len(channels)} FBG channels: {', '.join(f'`{c}`' for c in channels) or 'n/a'} "
        "(`f<fibre>_n<node>`). "
        f"{len(features)} features per sample, {_feature_context(meta.get('features'))}: "
        f"{', '.join(f'`{c}`' for c in features)}.",
        "",
        "## Model",
        "",
        f"Library `{result.library}`. Parameters:",
        "",
        *_table(["parameter", "value"], [[str(k), f"`{v}`"] for k, v in sorted((meta.get("params") or {}).items())]),
        "",
        f"Cross-validated score ({result.cv.select_by}, the selection criterion): "
        f"{_f(result.cv.mean, '.4f')} ± {_f(result.cv.std, '.4f')}.",
    ]
    chosen = result.cv.report.get("chosen", {})
    other = {k: v for k, v in chosen.items() if k != result.cv.select_by and isinstance(v, dict) and "mean" in v}
    for k, v in other.items():
        lines.append(f"Also reported ({k}): {_f(v.get('mean'), '.4f')} ± {_f(v.get('std'), '.4f')}.")
    oof = (meta.get("cv") or {}).get("out_of_fold")
    if oof:
        lines.append(
            "Out of fold (each offline sample predicted by a model that did not see its placement, with the "
            f"hysteresis below; events against {_reference(oof)}; 95 % intervals in brackets): balanced accuracy "
            f"{_cell(oof, 'balanced_accuracy', '.3f')}, {_cell(oof, 'false_alarms_per_min', '.2f')} false alarms "
            f"per minute, {_f(oof.get('n_missed'), '.0f')} of {_f(oof.get('n_events'), '.0f')} contacts missed "
            f"({_cell(oof, 'missed_share', '.1%')}), latency p95 {_cell(oof, 'latency_p95_ms', '.0f')} ms."
        )
        if oof.get("by_kind"):
            lines += ["", "Out of fold by kind of offline session:", "", *_figures_table(oof["by_kind"])]
    th = ev.thresholds
    lines += [
        "",
        "## Decision thresholds",
        "",
        f"Hysteresis (chosen in training from the out-of-fold probabilities by `model.threshold_rule`, docs/training.md): "
        f"alarm on at P >= {th.on:.3f}, "
        f"off at P <= {th.off:.3f}, each state held at least {th.min_hold_s:.2f} s. Sample-level accuracy, "
        f"balanced accuracy and F1 use P >= {cfg.sample_threshold:g}; event figures use the hysteresis.",
        "",
        "## Results on unseen sessions",
        "",
        "Sample figures (accuracy, balanced accuracy, F1, AUCs, Brier) against the vision labels, as in the "
        f"paper; event figures (contacts, missed, false alarms, latency) against {_reference(overall)}. "
        "95 % intervals in brackets: missed share Wilson, false alarms per minute exact Poisson, latency "
        f"bootstrapped over events, balanced accuracy bootstrapped over the {_f(overall.get('n_sessions'), '.0f')} "
        "sessions (none where a kind has one session).",
        "",
        *_figures_table({"all": overall, **ev.metrics["by_kind"]}),
        "",
        "Event figures against the vision labels (the camera's onset, quantised to its frames):",
        "",
        *_events_table({"all": overall, **ev.metrics["by_kind"]}, VISION_SUFFIX),
        "",
    ]
    gt = ev.metrics.get("ground_truth")
    if gt:
        lines += ["Every figure against the simulator's ground truth:", "", *_figures_table({"all": gt["overall"], **gt["by_kind"]}), ""]
    lines += [
        f"A contact is a run of collision labels (runs closer than {cfg.events.merge_gap_s:g} s merged, "
        f"shorter than {cfg.events.min_duration_s:g} s ignored); it is detected when the alarm is on within "
        f"{cfg.events.match_tolerance_s:g} s of it, latency counted from its first sample in the reference "
        "(negative: the alarm came before the contact's onset; against the vision labels, before the camera saw "
        "it). False alarms are alarms that touch no contact, per minute of free motion. A vision-label onset is quantised to the camera's frames: it lies within "
        "one frame period (33 ms at 30 Hz; ±17 ms with the default nearest-frame alignment) of the true onset, "
        "plus the error of the camera-offset estimate, so a latency against the vision labels cannot resolve "
        "less than that; the headline latency is against ground truth where recorded.",
        "",
        "## Libraries compared",
        "",
        *_table(
            [
                "library", "version", f"CV ({result.cv.select_by})", "out-of-fold false alarms/min",
                "out-of-fold latency p95, vision (ms)", "bal. acc.", "latency p95 (ms)", "false alarms/min", "gates",
            ],
            [
                [
                    r.library,
                    str(r.version or "n/a"),
                    _f(r.cv.mean, ".4f"),
                    _cell(((r.metadata.get("cv") or {}).get("out_of_fold") or {}), "false_alarms_per_min", ".2f"),
                    _cell_suffixed(((r.metadata.get("cv") or {}).get("out_of_fold") or {}), "latency_p95_ms" + VISION_SUFFIX, ".0f"),
                    _cell(r.evaluation.metrics["overall"], "balanced_accuracy", ".3f"),
                    _cell(r.evaluation.metrics["overall"], "latency_p95_ms", ".0f"),
                    _cell(r.evaluation.metrics["overall"], "false_alarms_per_min", ".2f"),
                    "pass" if not r.failures else "fail: " + "; ".join(r.failures),
                ]
                for r in results
            ],
        ),
        "",
        "## Gates",
        "",
        *_table(["gate", "value"], [[k, _f(v, "g") if v is not None else "off"] for k, v in cfg.gates.model_dump().items()]),
        "",
        (
            "Among the libraries whose out-of-fold figures (events against the vision labels) pass these gates, "
            f"the winner is the one with {rule_phrase(cfg.rank_by)} (`evaluate.rank_by`; among all, the best "
            "cross-validated score when none passes); "
            if cfg.cv_gates
            else "The winner is the library with the best cross-validated score; "
        )
        + "it becomes champion only if it passes every gate on the unseen sessions, else candidate.",
        "",
    ]
    if label_quality:
        lq = label_quality["overall"]
        lines += [
            "## Vision labels against ground truth",
            "",
            f"Balanced accuracy {_f(lq.get('balanced_accuracy'))}; the camera label starts "
            f"{_f(lq.get('latency_median_ms'), '.0f')} ms (median) after the true contact; it missed "
            f"{_f(lq.get('missed_share'), '.1%')} of true contacts.",
            "",
        ]
    lines += model_card_location_section(result, results)
    lines += ["## Known limits", "", *(f"- {x}" for x in known_limits(result, cfg, label_quality)), ""]
    return "\n".join(lines)


def _loc_cell(block: dict[str, Any] | None, key: str, fmt: str = ".2f") -> str:
    if not block or key not in block:
        return "n/a"
    ci = block.get(key + "_ci95")
    return f"{block[key]:{fmt}}" + (f" [{ci[0]:{fmt}}, {ci[1]:{fmt}}]" if ci else "")


def _regressor_words(name: str, t: dict[str, Any]) -> str:
    """What the ``name`` regressor is, from its metadata.json ``targets`` entry."""
    baseline = t.get("baseline") or {}
    profile = f"a degree-{baseline.get('degree')} polynomial of the cable residuals' profile"
    if baseline.get("power"):
        magnitude = "the square root of the cable residuals' magnitude" if baseline["power"] == 0.5 else "the cable residuals' magnitude"
        profile = f"{magnitude} times a degree-{baseline.get('degree')} polynomial of their profile"
    clip = t.get("clip")
    span = f", clipped to the {clip[0]:.1f}-{clip[1]:.1f} {t.get('unit', '')} its labels span" if clip else ""
    if t.get("params") is None and baseline.get("kind") == "residual_profile_polynomial":
        what = f"{name} the square of {profile} (clipped at 0)" if t.get("transform") == "sqrt" else f"{name} {profile}"
        checked = ((t.get("cv") or {}).get("transfer_check") or {}).get("ran")
        why = "by more than one standard error" + (", and on every kind of offline contact when fitted on the others" if checked else "")
        return f"{what} alone{span} (no trees improved on it out of fold {why})"
    params = t.get("params") or {}
    words = f"{name} `{params.get('n_estimators')}` trees of depth `{params.get('max_depth')}`"
    if t.get("transform") == "sqrt":
        words += " fitted to its square root (the output is the square of their clipped sum)"
    if baseline.get("kind") == "residual_profile_polynomial":
        words += f" correcting {profile} (the output is their sum plus it)"
    return words + span


def model_card_location_section(result: LibraryResult, results: list[LibraryResult]) -> list[str]:
    """Where and how hard: the regressors in model.onnx (evaluation.location)."""
    loc = result.evaluation.metrics.get("location")
    if not loc:
        return []
    targets = result.metadata.get("targets") or {}
    own = result.metadata.get("regressor_columns") or []
    features = result.metadata.get("features") or {}
    cable = ""
    if features.get("cable_model") is not None:
        cubic = " and the cube of the tension difference" if features.get("cable_map") == "tension_cubic" else ""
        cable = f", the cable residuals being the bending a map of the cables' tensions and strokes{cubic}, fitted on the offline free sweeps, does not explain"
    inputs = (
        f" They read the detector's FBG features and {len(own)} inputs of their own from the motor state "
        f"(`{own[0]}` ... `{own[-1]}`; the detector never reads them{cable}): without a motor state the alarm sounds, "
        "with no location or force."
        if own
        else ""
    )
    lines = [
        "## Contact location and force",
        "",
        "The same model.onnx computes the contact's arc length from the base (`location`, mm; trained on the "
        "vision labels of the offline contact samples) and, where the recordings label it, the contact force "
        f"(`force`, N); the runner sends both while the state is collision.{inputs} Chosen by grouped CV: "
        + "; ".join(
            _regressor_words(name, t)
            + f", out-of-fold median |error| {_f((t.get('cv') or {}).get('chosen', {}).get('median_abs'), '.2f')} {t.get('unit')}"
            for name, t in targets.items()
        )
        + ". On the unseen sessions (95 % intervals over contact events in brackets; goals: median 0.7 mm, p90 2 mm, force 10 %):",
        "",
    ]
    rows = []
    for kind, block in {"all": (loc.get("ground_truth") or {}).get("overall"), **((loc.get("ground_truth") or {}).get("by_kind") or {})}.items():
        vision = (loc.get("vision") or {}).get("overall" if kind == "all" else "by_kind", {})
        vision = vision if kind == "all" else vision.get(kind)
        force = (loc.get("force") or {}).get("overall" if kind == "all" else "by_kind", {})
        force = force if kind == "all" else force.get(kind)
        rows.append([
            kind,
            _loc_cell(block, "median_abs_mm"), _loc_cell(block, "p90_abs_mm"), _loc_cell(block, "median_abs_pct", ".1f"),
            _loc_cell(vision, "median_abs_mm"),
            _loc_cell(force, "median_abs_n"), _loc_cell((force or {}).get("relative"), "median_abs_pct", ".0f"),
        ])
    lines += _table(
        ["kind", "location median (mm)", "p90 (mm)", "median (% of CM)", "vs vision: median (mm)", "force median (N)", "force median (%)"],
        rows,
    )
    pressed = (loc.get("ground_truth_above_force_min") or {}).get("overall")
    by_force = loc.get("error_by_force") or {}
    if pressed and by_force:
        bands = "; ".join(
            f"{b['force_lo_n']:g}{'+' if b['force_hi_n'] is None else '-' + format(b['force_hi_n'], 'g')} N "
            f"{b['median_abs_mm']:.2f} / {b['p90_abs_mm']:.2f} mm ({100 * b['share']:.0f} %)"
            for b in by_force.values()
        )
        lines += ["", f"On the true contacts above {loc['ground_truth_above_force_min']['force_min_n']:g} N (those the force figures count) "
                  f"the location reads {_loc_cell(pressed, 'median_abs_mm')} mm median, p90 {_loc_cell(pressed, 'p90_abs_mm')}. "
                  f"By true force (median / p90, share of the contact samples): {bands}."]
    lines += ["", "Every library, against ground truth (all kinds): " + "; ".join(
        f"{r.library} {_loc_cell(((r.evaluation.metrics.get('location') or {}).get('ground_truth') or {}).get('overall'), 'median_abs_mm')} mm"
        for r in results
    ) + ". Error by true arc length: `reports/figures/evaluate/location_<library>.png`.", ""]
    return lines


def _reference(block: dict[str, Any]) -> str:
    return "the simulator's ground truth" if block.get("events_vs_ground_truth") else "the vision labels"


def _feature_context(spec: Any) -> str:
    """What a sample's features are computed from: its own channels, and with
    temporal features (``features.temporal.lags_ms``) the stream's last lags."""
    lags = ((spec or {}).get("temporal") or {}).get("lags_ms") if isinstance(spec, dict) else None
    if not lags:
        return "computed from that sample's channels alone"
    return (
        "computed from that sample's channels and, causally, the stream's last "
        f"{max(lags):g} ms (changes over {', '.join(f'{x:g}' for x in lags)} ms, the same online)"
    )


def known_limits(result: LibraryResult, cfg: EvaluateConfig, label_quality: dict[str, dict] | None) -> list[str]:
    """Fixed caveats of the method plus the weaknesses this evaluation measured."""
    ev = result.evaluation
    out = [
        "The reference is the camera's label, which lags and sometimes misses the physical contact; "
        "a detector can be right where the label is wrong.",
        "Trained on the offline obstacle at a few placements; other stiffnesses, shapes and places are "
        "covered only as far as the unseen sessions above show.",
        "The CM bends in a plane; out-of-plane contact and other CMs or sensor layouts are untested.",
        "Features see one sample's shape (and, with temporal features, how it changed over the last "
        "fraction of a second): a contact that bends the CM into a shape, and along a path, that free "
        "motion also reaches cannot be told apart.",
    ]
    for kind, block in ev.metrics["by_kind"].items():
        bacc = block.get("balanced_accuracy")
        if bacc is not None and cfg.gates.min_balanced_accuracy is not None and bacc < cfg.gates.min_balanced_accuracy:
            out.append(f"Weak on {kind}: balanced accuracy {bacc:.3f} (gate {cfg.gates.min_balanced_accuracy:g}).")
        if block.get("missed_share", 0) > 0:
            out.append(f"Missed {block['missed_share']:.0%} of {kind} contacts ({block['n_missed']:.0f} of {block['n_events']:.0f}).")
    n_sessions = ev.metrics["overall"].get("n_sessions", 0)
    if n_sessions < 10:
        out.append(
            f"Balanced accuracy's interval is a bootstrap over only {n_sessions:.0f} unseen sessions "
            "(none per kind with one session): read it as rough."
        )
    if result.failures:
        out.append("Failed gates: " + "; ".join(result.failures) + ".")
    if label_quality and label_quality["overall"].get("balanced_accuracy", 1.0) < 0.95:
        out.append(
            f"Vision labels agree with ground truth only to balanced accuracy "
            f"{label_quality['overall']['balanced_accuracy']:.3f}: figures against them carry that error."
        )
    return out
