"""The model card's location and force section says what the regressors are."""

from __future__ import annotations

from types import SimpleNamespace

from contactguard.evaluation.report import model_card_location_section


def _result(force_transform: str) -> SimpleNamespace:
    block = {"median_abs_mm": 1.9, "median_abs_mm_ci95": [1.6, 2.3], "p90_abs_mm": 6.2, "median_abs_pct": 5.3}
    force = {"median_abs_n": 0.063, "relative": {"median_abs_pct": 9.2}}
    metrics = {"location": {"ground_truth": {"overall": block, "by_kind": {}}, "vision": {"overall": block}, "force": {"overall": force}}}
    targets = {
        "location": {"unit": "mm", "transform": "none", "params": {"n_estimators": 150, "max_depth": 3}, "cv": {"chosen": {"median_abs": 1.53}}},
        "force": {"unit": "N", "transform": force_transform, "params": {"n_estimators": 150, "max_depth": 3}, "cv": {"chosen": {"median_abs": 0.10}}},
    }
    return SimpleNamespace(library="sklearn_gbm", evaluation=SimpleNamespace(metrics=metrics), metadata={"targets": targets})


def test_the_card_says_when_the_force_is_fitted_as_its_square_root() -> None:
    text = "\n".join(model_card_location_section(_result("sqrt"), []))
    assert "force `150` trees of depth `3` fitted to its square root" in text
    assert "location `150` trees of depth `3`, out-of-fold median |error| 1.53 mm" in text
    assert "square root" not in "\n".join(model_card_location_section(_result("none"), []))
