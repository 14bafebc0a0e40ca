"""The model card's location and force section says what the regressors are."""

from __future__ import annotations

from types import SimpleNamespace

from contactguard.evaluation.report import model_card_location_section


def _result(
    force_transform: str, baseline: dict | None = None, trees: bool = True, force_baseline: dict | None = None, force_trees: bool = True
) -> SimpleNamespace:
    block = {"median_abs_mm": 1.9, "median_abs_mm_ci95": [1.6, 2.3], "p90_abs_mm": 6.2, "median_abs_pct": 5.3}
    force = {"median_abs_n": 0.063, "relative": {"median_abs_pct": 9.2}}
    metrics = {"location": {"ground_truth": {"overall": block, "by_kind": {}}, "vision": {"overall": block}, "force": {"overall": force}}}
    targets = {
        "location": {"unit": "mm", "transform": "none", "baseline": baseline or {"kind": "none"}, "params": {"n_estimators": 150, "max_depth": 3} if trees else None, "cv": {"chosen": {"median_abs": 1.53}}},
        "force": {
            "unit": "N", "transform": force_transform, "baseline": force_baseline or {"kind": "none"},
            "params": {"n_estimators": 150, "max_depth": 3} if force_trees else None, "cv": {"chosen": {"median_abs": 0.10}},
        },
    }
    return SimpleNamespace(library="sklearn_gbm", evaluation=SimpleNamespace(metrics=metrics), metadata={"targets": targets})


def test_the_card_says_when_the_force_is_fitted_as_its_square_root() -> None:
    text = "\n".join(model_card_location_section(_result("sqrt"), []))
    assert "force `150` trees of depth `3` fitted to its square root" in text
    assert "location `150` trees of depth `3`, out-of-fold median |error| 1.53 mm" in text
    assert "square root" not in "\n".join(model_card_location_section(_result("none"), []))


def test_the_card_says_when_the_location_corrects_a_profile_baseline() -> None:
    baseline = {"kind": "residual_profile_polynomial", "degree": 3, "alpha": 1.0, "columns": [35, 36, 37, 38, 39, 40]}
    text = "\n".join(model_card_location_section(_result("sqrt", baseline), []))
    assert "location `150` trees of depth `3` correcting a degree-3 polynomial of the cable residuals' profile" in text
    assert "profile" not in "\n".join(model_card_location_section(_result("sqrt"), []))
    alone = "\n".join(model_card_location_section(_result("sqrt", baseline, trees=False), []))
    assert "location a degree-3 polynomial of the cable residuals' profile alone (no trees improved on it out of fold by more than one standard error" in alone
    assert "location `" not in alone


def test_the_card_says_when_the_force_is_a_magnitude_baseline() -> None:
    baseline = {"kind": "residual_profile_polynomial", "degree": 2, "alpha": 1.0, "power": 0.5, "columns": [35, 36, 37, 38, 39, 40]}
    alone = "\n".join(model_card_location_section(_result("sqrt", force_baseline=baseline, force_trees=False), []))
    assert (
        "force the square of the square root of the cable residuals' magnitude times a degree-2 polynomial of their profile "
        "(clipped at 0) alone (no trees improved on it out of fold by more than one standard error), out-of-fold median |error| 0.10 N"
    ) in alone
    assert "force `" not in alone
    linear = {**baseline, "power": 1.0}
    text = "\n".join(model_card_location_section(_result("none", force_baseline=linear), []))
    assert "force `150` trees of depth `3` correcting the cable residuals' magnitude times a degree-2 polynomial of their profile" in text


def test_the_card_says_how_the_location_error_grows_as_the_force_falls() -> None:
    result = _result("sqrt")
    loc = result.evaluation.metrics["location"]
    loc["ground_truth_above_force_min"] = {"force_min_n": 0.2, "overall": {"median_abs_mm": 0.9, "median_abs_mm_ci95": [0.8, 1.0], "p90_abs_mm": 2.4}}
    loc["error_by_force"] = {
        "0-0.2N": {"force_lo_n": 0.0, "force_hi_n": 0.2, "n": 10, "share": 0.13, "median_abs_mm": 3.1, "p90_abs_mm": 8.0},
        "0.2+N": {"force_lo_n": 0.2, "force_hi_n": None, "n": 67, "share": 0.87, "median_abs_mm": 0.9, "p90_abs_mm": 2.4},
    }
    text = "\n".join(model_card_location_section(result, []))
    assert "On the true contacts above 0.2 N (those the force figures count) the location reads 0.90 [0.80, 1.00] mm median, p90 2.40" in text
    assert "0-0.2 N 3.10 / 8.00 mm (13 %); 0.2+ N 0.90 / 2.40 mm (87 %)" in text
    assert "On the true contacts above" not in "\n".join(model_card_location_section(_result("sqrt"), []))


def test_the_card_says_the_location_is_clipped_and_checked_across_kinds() -> None:
    """Where train clipped the location to its labels' span and the transfer
    check ran, the card says both; the trees' line gets the span too."""
    baseline = {"kind": "residual_profile_polynomial", "degree": 3, "alpha": 1.0, "columns": [35, 36, 37, 38, 39, 40]}
    result = _result("sqrt", baseline, trees=False)
    loc = result.metadata["targets"]["location"]
    loc["clip"] = [10.94, 35.0]
    loc["cv"]["transfer_check"] = {"rule": "kinds", "ran": True, "kinds": {"placement": 2388, "probe": 1612}, "dropped": ["n150_d3"]}
    text = "\n".join(model_card_location_section(result, []))
    assert (
        "location a degree-3 polynomial of the cable residuals' profile alone, clipped to the 10.9-35.0 mm its labels span "
        "(no trees improved on it out of fold by more than one standard error, and on every kind of offline contact when fitted on the others)"
    ) in text
    trees = _result("sqrt", baseline)
    trees.metadata["targets"]["location"]["clip"] = [10.94, 35.0]
    assert "(the output is their sum plus it), clipped to the 10.9-35.0 mm its labels span" in "\n".join(model_card_location_section(trees, []))


def test_the_card_names_the_cable_map_the_residuals_are_taken_against() -> None:
    result = _result("sqrt")
    result.metadata["regressor_columns"] = ["n0_cable_res_x_ppm", "cable_res_norm_ppm"]
    result.metadata["features"] = {"cable_model": [[0.0] * 6] * 5, "cable_map": "tension_cubic"}
    text = "\n".join(model_card_location_section(result, []))
    assert "a map of the cables' tensions and strokes and the cube of the tension difference, fitted on the offline free sweeps" in text
    result.metadata["features"] = {"cable_model": [[0.0] * 6] * 4}
    text = "\n".join(model_card_location_section(result, []))
    assert "a map of the cables' tensions and strokes, fitted on" in text and "cube" not in text
