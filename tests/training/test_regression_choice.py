"""Which location or force configuration train keeps (training.regression):
trees must beat the simpler choice by more than the folds' noise to be kept;
what it keeps is what model.onnx computes and metadata.json says."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from contactguard.errors import ModelError
from contactguard.learners.config import RegressionConfig
from contactguard.training.regression import choose, fold_of
from contactguard.tuning.data import OfflineData


def _row(label: str, complexity: int, folds: list[float]) -> dict[str, Any]:
    return {"label": label, "complexity": complexity, "folds": folds, "out_of_fold": {"mean_abs": float(np.mean(folds))}}


def test_a_simpler_choice_within_the_folds_noise_is_kept() -> None:
    """The trees are better on average but worse in two folds of three: the
    baseline alone is kept; with select_rule min, the trees."""
    search = [_row("the baseline alone", 0, [2.50, 1.29, 1.41]), _row("150 trees, depth 3", 450, [1.55, 1.34, 2.01]), _row("depth 5", 750, [1.77, 1.42, 2.53])]
    assert choose(search, RegressionConfig(select_rule="one_se"))["label"] == "the baseline alone"
    assert choose(search, RegressionConfig(select_rule="min"))["label"] == "150 trees, depth 3"


def test_trees_that_beat_it_in_every_fold_are_kept() -> None:
    search = [_row("the baseline alone", 0, [2.5, 2.0, 2.2]), _row("150 trees, depth 3", 450, [1.5, 1.0, 1.4]), _row("depth 5", 750, [1.4, 1.0, 1.45])]
    # depth 5 is the smallest (1.283 against 1.3), depth 3 well within its noise
    # (differences 0.1, 0, -0.05: mean 0.017, one standard error 0.044), the baseline alone far off
    assert choose(search, RegressionConfig(select_rule="one_se"))["label"] == "150 trees, depth 3"
    # trees that beat it in every fold by the same margin: no noise to hide in
    steady = [_row("the baseline alone", 0, [1.6, 1.5, 1.7]), _row("150 trees, depth 3", 450, [1.5, 1.4, 1.6])]
    assert choose(steady, RegressionConfig(select_rule="one_se"))["label"] == "150 trees, depth 3"


def test_a_configuration_without_a_finite_error_is_never_kept() -> None:
    search = [_row("the baseline alone", 0, [float("nan"), 1.0, 1.0]), _row("150 trees, depth 3", 450, [1.5, 1.4, 1.6])]
    for rule in ("one_se", "min"):
        assert choose(search, RegressionConfig(select_rule=rule))["label"] == "150 trees, depth 3"
    with pytest.raises(ModelError, match="no regressor configuration has a finite out-of-fold mean_abs"):
        choose(search[:1], RegressionConfig())


def test_every_row_is_predicted_in_one_fold_of_whole_placements() -> None:
    groups = np.repeat(np.array(["p0", "p1", "p2", "p3", "probe0", "probe1"]), 5)
    fold = fold_of(groups, RegressionConfig(group_folds=3))
    assert sorted(set(fold.tolist())) == [0, 1, 2]
    for g in np.unique(groups):
        assert len(set(fold[groups == g].tolist())) == 1


def _offline(columns: list[str], seed: int = 0) -> OfflineData:
    """Contacts at five places (one placement each), as align writes them."""
    from learners.test_baseline import pressed

    places = np.array([12.0, 18.0, 24.0, 30.0, 35.0])
    X, s, force = pressed(places, seed=seed)
    groups = np.array([f"p{int(np.argmin(np.abs(places - v)))}" for v in s])
    return OfflineData(
        X=X, y=np.ones(len(s), np.int32), groups=groups, spec={"feature_columns": columns}, data_hash="", path=Path("offline.parquet"),
        targets={"label_s_mm": s, "gt_force_n": force},
    )


RESIDUALS = ["f0", *(f"n{k}_cable_res_{axis}_ppm" for k in range(3) for axis in ("x", "y"))]
SMALL = {"n_estimators": [20], "max_depth": [2], "learning_rate": [0.3], "max_rows": 1000, "fit_max_rows": 1000}


def test_the_baseline_alone_ships_as_its_export_and_says_so(monkeypatch: pytest.MonkeyPatch) -> None:
    """When the rule keeps the baseline alone: no knobs, no native parameters,
    its label in the report, and a model.onnx output that is the baseline's."""
    from contactguard.learners.baseline import ProfileBaseline
    from contactguard.learners.regressor import onnx_values
    from contactguard.training import regression

    data = _offline(RESIDUALS)
    monkeypatch.setattr(regression, "choose", lambda search, cfg: search[0])  # whatever the folds say
    fitted = regression.fit_target("sklearn_gbm", "location", data, RegressionConfig(**SMALL), seed=0, n_threads=1)
    assert fitted is not None
    info = fitted.info
    assert info["cv"]["grid"][0]["label"] == "the baseline alone" and info["cv"]["grid"][0]["complexity"] == 0
    assert info["cv"]["chosen_label"] == "the baseline alone" and info["params"] is None and info["native_params"] == {}
    assert info["baseline"]["kind"] == "residual_profile_polynomial" and info["baseline"]["reads"] == RESIDUALS[1:]
    assert info["baseline"]["weight"] == "sqrt_magnitude"  # the location's default
    rows = regression.sample_rows(len(data.y), 1000, 1)
    labels = data.targets["label_s_mm"][rows]
    alone = ProfileBaseline(range(1, 7), weight="sqrt_magnitude").fit(data.X[rows], labels).predict(data.X)
    # clipped to the span of the labels it was fitted on (location_clip: labels)
    assert info["clip"] == [float(np.float32(labels.min())), float(np.float32(labels.max()))]
    assert np.abs(onnx_values(fitted.onnx, data.X, "location") - np.clip(alone, *info["clip"])).max() <= 1e-3


def test_without_cable_residuals_the_location_is_the_trees_alone_and_says_why() -> None:
    from contactguard.training import regression

    data = _offline([f"f{j}" for j in range(7)])
    fitted = regression.fit_target("sklearn_gbm", "location", data, RegressionConfig(**SMALL), seed=0, n_threads=1)
    assert fitted is not None
    assert fitted.info["baseline"]["kind"] == "none" and "no cable residuals" in fitted.info["baseline"]["why"]
    assert [r["label"] for r in fitted.info["cv"]["grid"]] == ["n20_d2_lr0.3_mfall_ss1"] and fitted.info["params"]["n_estimators"] == 20


def test_the_old_choice_is_one_switch_away() -> None:
    """location_baseline none and select_rule min: the trees alone, the smallest error of the grid."""
    from contactguard.training import regression

    cfg = RegressionConfig(**{**SMALL, "max_depth": [2, 3]}, location_baseline="none", select_rule="min")
    fitted = regression.fit_target("sklearn_gbm", "location", _offline(RESIDUALS), cfg, seed=0, n_threads=1)
    assert fitted is not None
    grid = fitted.info["cv"]["grid"]
    assert fitted.info["baseline"] == {"kind": "none"} and len(grid) == 2
    assert fitted.info["cv"]["chosen"] == min((r["out_of_fold"] for r in grid), key=lambda o: o["mean_abs"])


def test_the_force_is_the_square_of_its_magnitude_baseline_when_the_rule_keeps_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """The force's search starts with its baseline alone (the residuals'
    magnitude to the power 0.5, on the force's square root); kept, model.onnx's
    force is that baseline's clipped square, and metadata.json says which;
    force_baseline none gives the trees alone."""
    from contactguard.learners.baseline import ProfileBaseline
    from contactguard.learners.regressor import onnx_values
    from contactguard.training import regression

    data = _offline(RESIDUALS)
    monkeypatch.setattr(regression, "choose", lambda search, cfg: search[0])
    fitted = regression.fit_target("sklearn_gbm", "force", data, RegressionConfig(**SMALL), seed=0, n_threads=1)
    assert fitted is not None
    info = fitted.info
    assert info["transform"] == "sqrt" and info["cv"]["chosen_label"] == "the baseline alone" and info["params"] is None
    assert info["baseline"] | {"columns": None} == {
        "kind": "residual_profile_polynomial", "degree": 2, "alpha": 1.0, "power": 0.5, "weight": "none", "columns": None,
        "reads": RESIDUALS[1:],
    }
    rows = regression.sample_rows(len(data.y), 1000, 1)
    force = data.targets["gt_force_n"]
    alone = ProfileBaseline(range(1, 7), degree=2, power=0.5).fit(data.X[rows], np.sqrt(force[rows])).predict(data.X)
    np.testing.assert_allclose(onnx_values(fitted.onnx, data.X, "force"), np.maximum(alone, 0) ** 2, rtol=1e-4, atol=1e-4)
    off = regression.fit_target("sklearn_gbm", "force", data, RegressionConfig(**SMALL, force_baseline="none"), seed=0, n_threads=1)
    assert off is not None and off.info["baseline"] == {"kind": "none"} and off.info["params"]["n_estimators"] == 20


def test_trees_that_do_not_carry_to_another_kind_of_contact_are_not_kept() -> None:
    """Trees that beat the baseline alone in every grouped fold but err more
    on the stylus when fitted on the obstacle placements (or the other way
    round) are dropped before the rule; with transfer_check none they are kept."""
    from contactguard.training.regression import transfers

    alone = _row("the baseline alone", 0, [2.5, 2.0, 2.2]) | {"across_kinds": {"placement": 11.4, "probe": 17.9}}
    worse = _row("150 trees, depth 3", 450, [1.5, 1.0, 1.4]) | {"across_kinds": {"placement": 11.8, "probe": 17.7}}
    better = _row("depth 5", 750, [1.6, 1.1, 1.5]) | {"across_kinds": {"placement": 11.0, "probe": 17.9}}
    assert not transfers(worse, alone) and transfers(better, alone)
    assert not transfers(worse | {"across_kinds": {"placement": float("nan"), "probe": 1.0}}, alone)
    for row in (worse, better):
        row["transfers"] = transfers(row, alone)
    assert choose([alone, worse, better], RegressionConfig())["label"] == "depth 5"
    assert choose([alone, worse], RegressionConfig())["label"] == "the baseline alone"
    assert choose([alone, worse], RegressionConfig(select_rule="min"))["label"] == "the baseline alone"
    # rows without the check (transfer_check none, or a search an analysis builds) are all candidates
    plain = [{k: v for k, v in r.items() if k not in ("across_kinds", "transfers")} for r in (alone, worse)]
    assert choose(plain, RegressionConfig())["label"] == "150 trees, depth 3"


def _two_kinds(seed: int = 0) -> OfflineData:
    """:func:`_offline`'s placements, and stylus sessions touching the same places."""
    a, b = _offline(RESIDUALS, seed=seed), _offline(RESIDUALS, seed=seed + 1)
    return OfflineData(
        X=np.vstack([a.X, b.X]), y=np.ones(len(a.y) + len(b.y), np.int32),
        groups=np.array([*a.groups, *(f"probe{g[1:]}" for g in b.groups)], dtype=object),
        spec=a.spec, data_hash="", path=a.path,
        targets={k: np.concatenate([a.targets[k], b.targets[k]]) for k in a.targets},  # type: ignore[index]
    )


def test_the_transfer_check_is_in_metadata_and_the_choice_obeys_it() -> None:
    """Every row of the search is scored across the two kinds; the chosen row
    carries (no more error than the baseline alone on either kind), the
    dropped ones are listed and do not; with one kind the check says why it did not run."""
    from contactguard.training import regression

    cfg = RegressionConfig(**{**SMALL, "max_depth": [2, 4]})
    fitted = regression.fit_target("sklearn_gbm", "location", _two_kinds(), cfg, seed=0, n_threads=1)
    assert fitted is not None
    cv = fitted.info["cv"]
    check, grid = cv["transfer_check"], cv["grid"]
    assert check["rule"] == "kinds" and check["ran"] and set(check["kinds"]) == {"placement", "probe"}
    alone = grid[0]
    assert all(set(r["across_kinds"]) == {"placement", "probe"} for r in grid)
    for r in grid[1:]:
        carries = all(r["across_kinds"][k] <= alone["across_kinds"][k] for k in alone["across_kinds"])
        assert r["transfers"] == carries and (r["label"] in check["dropped"]) == (not carries)
    chosen = next(r for r in grid if r["label"] == cv["chosen_label"])
    assert chosen["transfers"]
    one = regression.fit_target("sklearn_gbm", "location", _offline(RESIDUALS), cfg, seed=0, n_threads=1)
    assert one is not None and one.info["cv"]["transfer_check"]["ran"] is False and "kinds" in one.info["cv"]["transfer_check"]["why"]
    assert "across_kinds" not in one.info["cv"]["grid"][1]
    off = regression.fit_target("sklearn_gbm", "location", _two_kinds(), RegressionConfig(**SMALL, transfer_check="none"), seed=0, n_threads=1)
    assert off is not None and off.info["cv"]["transfer_check"] == {"rule": "none"}
