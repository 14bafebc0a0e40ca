"""The profile baselines (learners.baseline): a contact between the places the
regressor was shown is placed between them, on either side of the bend; a
force beyond the largest it was shown is estimated in proportion; the export
reproduces them, and the runner's walk reproduces the export."""

from __future__ import annotations

import numpy as np
import onnx
import pytest

from contactguard.errors import ModelError
from contactguard.learners.base import Knobs
from contactguard.learners.baseline import ProfileBaseline, along_profile, residual_columns
from contactguard.learners.regressor import PARITY_ATOL, Regressor, merge_outputs, onnx_values

NODES_MM = np.array([8.0, 17.5, 27.0])


def contacts(places_mm: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows (a feature column, then x, y residuals per node, ppm) of point
    contacts at ``places_mm``: each node bends by the moment F (s - x_n) where
    the contact lies beyond it, a little ahead of it where not (the cable's
    share); either side of the bend, at random forces, with 2 ppm noise."""
    X, s, _ = pressed(places_mm, seed)
    return X, s


def pressed(places_mm: np.ndarray, seed: int, force_n: tuple[float, float] = (0.2, 2.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`contacts` with forces drawn from ``force_n`` (N), and those forces."""
    rng = np.random.default_rng(seed)
    s = rng.choice(places_mm, 3000) + rng.normal(0, 0.3, 3000)
    force = rng.uniform(*force_n, len(s))
    side = rng.choice([-1.0, 1.0], len(s))
    moment = force[:, None] * (np.maximum(s[:, None] - NODES_MM, 0.0) + 0.05 * s[:, None])
    along = side[:, None] * 40.0 * moment
    r = np.empty((len(s), 7))
    r[:, 0] = rng.normal(size=len(s))  # a feature that tells nothing of the place
    r[:, 1::2] = along + rng.normal(0, 2.0, along.shape)
    r[:, 2::2] = 0.02 * along + rng.normal(0, 2.0, along.shape)
    return r.astype(np.float32), s, force


def test_a_contact_between_the_places_it_was_shown_is_placed_between_them() -> None:
    """Trees hold the nearest place they were shown; with the baseline the
    regressor places contacts at 20 and 31 mm, never shown, within half the trees' error."""
    X, y = contacts(np.array([12.0, 24.0, 35.0]), seed=0)
    Xt, yt = contacts(np.array([20.0, 31.0]), seed=1)
    knobs = Knobs(n_estimators=100, max_depth=3, learning_rate=0.2)
    trees = np.abs(Regressor("sklearn_gbm", knobs).fit(X, y).predict(Xt) - yt)
    based = np.abs(Regressor("sklearn_gbm", knobs, baseline=ProfileBaseline(range(1, 7))).fit(X, y).predict(Xt) - yt)
    assert np.median(trees) > 2.0  # the trees alone put them at a place they saw
    assert np.median(based) < np.median(trees) / 2


def test_a_force_beyond_the_largest_it_was_shown_is_estimated_in_proportion() -> None:
    """Trees hold the largest force they were shown; the magnitude baseline
    (the force's: the square root of the residuals' magnitude times a quadratic
    of their profile, on the force's square root) carries on in proportion, so
    forces of 3 to 6 N after training on 0.2 to 2 N read within 10 %."""
    X, _, f = pressed(np.array([12.0, 24.0, 35.0]), seed=6)
    Xt, _, ft = pressed(np.array([18.0, 30.0]), seed=7, force_n=(3.0, 6.0))
    knobs = Knobs(n_estimators=100, max_depth=3, learning_rate=0.2)
    trees = np.abs(Regressor("sklearn_gbm", knobs, transform="sqrt").fit(X, f).predict(Xt) / ft - 1)
    force = ProfileBaseline(range(1, 7), degree=2, power=0.5)
    alone = np.abs(Regressor("sklearn_gbm", knobs, transform="sqrt", baseline=force, trees=False).fit(X, f).predict(Xt) / ft - 1)
    assert np.median(trees) > 0.3  # held at about the largest it saw
    assert np.median(alone) < 0.1


def test_weighing_rows_by_their_magnitude_keeps_grazes_from_pulling_the_fit() -> None:
    """Grazes (under 0.8 N here) whose residuals are mostly noise (150 ppm)
    pull an unweighted fit off; weighed by the square root of the profile's
    magnitude, the baseline places the presses it was not shown better."""
    X, s, f = pressed(np.array([12.0, 24.0, 35.0]), seed=8)
    graze = f < 0.8
    X[graze, 1:] += np.random.default_rng(9).normal(0, 150.0, (int(graze.sum()), 6)).astype(np.float32)
    Xt, st, ft = pressed(np.array([18.0, 30.0]), seed=10, force_n=(0.8, 2.0))
    plain = np.median(np.abs(ProfileBaseline(range(1, 7)).fit(X, s).predict(Xt) - st))
    weighed = np.median(np.abs(ProfileBaseline(range(1, 7), weight="sqrt_magnitude").fit(X, s).predict(Xt) - st))
    assert weighed < 0.5 * plain
    assert ProfileBaseline(range(1, 7), weight="sqrt_magnitude").to_dict()["weight"] == "sqrt_magnitude"


def test_the_profile_reads_a_contact_on_either_side_of_the_bend_alike() -> None:
    X, _ = contacts(np.array([30.0]), seed=2)
    np.testing.assert_allclose(along_profile(X[:, 1:]), along_profile(-X[:, 1:]), atol=1e-12)


@pytest.mark.parametrize("power", [0.0, "the force's"])
@pytest.mark.parametrize("trees", [True, False])
@pytest.mark.parametrize("transform", ["none", "sqrt"])
@pytest.mark.parametrize("library", ["sklearn_gbm", "sklearn_hist", "xgboost", "lightgbm"])
def test_the_export_with_its_baseline_gives_the_native_values(library: str, transform: str, trees: bool, power: float | str) -> None:
    """model.onnx's location (the trees, or one leaf of 0 without them, then Add
    of the baseline) is the native regressor's within the parity tolerance, for
    every library, merged into a classifier's graph whose opset it may raise
    (LightGBM's 9); and so is a force's, whose baseline's terms are times a
    power of the residuals' magnitude (0.5 on a square-root target, else 1)."""
    from contactguard.learners import build

    X, y = contacts(np.array([12.0, 24.0, 35.0]), seed=3)
    p = (0.5 if transform == "sqrt" else 1.0) if power == "the force's" else 0.0
    knobs = Knobs(n_estimators=30, max_depth=3, learning_rate=0.3)
    reg = Regressor(library, knobs, transform=transform, baseline=ProfileBaseline(range(1, 7), power=p), trees=trees).fit(X, y)
    if not trees:  # the baseline alone: nothing the trees add
        np.testing.assert_allclose(reg.predict(X), np.maximum(ProfileBaseline(range(1, 7), power=p).fit(X, np.sqrt(y) if transform == "sqrt" else y).predict(X), 0) ** (2 if transform == "sqrt" else 1))
        assert reg.native_params(X.shape[1]) == {}
    clf = build(library, knobs).fit(X, (X[:, 0] > 0).astype(int))
    merged = merge_outputs(clf.to_onnx(), {"location": reg.to_onnx("location")})
    onnx.checker.check_model(merged)
    assert np.abs(onnx_values(merged, X, "location") - reg.predict(X)).max() <= PARITY_ATOL


@pytest.mark.parametrize(
    ("power", "constant", "value", "why"),
    [(0.0, "one", np.full(1, 2.0), "constants are not the ones"), (0.5, "power", np.asarray(0.25), "constants have other shapes")],
)
def test_a_baseline_the_runner_does_not_recognise_falls_back_to_onnx_runtime(power: float, constant: str, value: np.ndarray, why: str) -> None:
    """A graph whose baseline constants were changed (not what learners.baseline
    writes: another constant, a magnitude power it does not write) is not walked
    by numba: ONNX Runtime gives the value, with a note saying why."""
    from onnx import numpy_helper

    from contactguard.online.predictor import select_regressor

    X, y = contacts(np.array([12.0, 24.0, 35.0]), seed=4)
    base = ProfileBaseline(range(1, 7), power=power)
    model = Regressor("sklearn_gbm", Knobs(n_estimators=20, max_depth=3, learning_rate=0.3), baseline=base).fit(X, y).to_onnx("location")
    for i, t in enumerate(model.graph.initializer):
        if t.name.endswith(f"_baseline_{constant}"):
            model.graph.initializer[i].CopyFrom(numpy_helper.from_array(value, t.name))
    walk, note = select_regressor(model.SerializeToString(), "location", np.zeros(7, np.float32))
    assert walk.name == "onnxruntime" and why in note, note


def test_residual_columns_are_found_by_name_or_not_at_all() -> None:
    names = ["a", *(f"n{k}_cable_res_{axis}_ppm" for k in range(3) for axis in ("x", "y")), "cable_res_norm_ppm"]
    assert residual_columns(names) == [1, 2, 3, 4, 5, 6]
    assert residual_columns(names[:-3]) is None


def test_a_baseline_of_the_wrong_shape_is_refused_in_one_line() -> None:
    with pytest.raises(ModelError, match="reads 6 residual columns"):
        ProfileBaseline([0, 1, 2])
    with pytest.raises(ModelError, match="degree is 1 to 3"):
        ProfileBaseline(range(6), degree=4)
    with pytest.raises(ModelError, match="magnitude power is one of 0, 0.5, 1, got 2"):
        ProfileBaseline(range(6), power=2)
    with pytest.raises(ModelError, match="row weight is one of none, sqrt_magnitude, got 'force'"):
        ProfileBaseline(range(6), weight="force")
    X, y = contacts(np.array([20.0]), seed=5)
    with pytest.raises(ModelError, match="without trees it needs a baseline"):
        Regressor("sklearn_gbm", Knobs(), trees=False)
    with pytest.raises(ModelError, match="baseline reads column 9 of 7 inputs"):
        Regressor("sklearn_gbm", Knobs(n_estimators=5, max_depth=2, learning_rate=0.3), baseline=ProfileBaseline(range(4, 10))).fit(X, y)


def test_a_profile_unlike_any_it_was_fitted_on_is_placed_on_the_body_it_was_taught() -> None:
    """Fitted on contacts at 12-35 mm, the cubic, asked about profiles of
    another shape (the proximal node bent against the others), places them far
    off the body; clipped to the labels' span (the location's default) every
    estimate lies within 12-35 mm and the contacts it was fitted on move by at most the clip."""
    X, y = contacts(np.array([12.0, 24.0, 35.0]), seed=8)
    odd = X.copy()
    odd[:, 1:3] *= -3.0
    knobs = Knobs(n_estimators=30, max_depth=3, learning_rate=0.3)
    free = Regressor("sklearn_gbm", knobs, baseline=ProfileBaseline(range(1, 7)), trees=False).fit(X, y)
    held = Regressor("sklearn_gbm", knobs, baseline=ProfileBaseline(range(1, 7)), trees=False, clip=True).fit(X, y)
    lo, hi = held.span
    assert (free.predict(odd) < lo - 5).any() or (free.predict(odd) > hi + 5).any()
    assert lo <= held.predict(odd).min() and held.predict(odd).max() <= hi
    np.testing.assert_array_equal(held.predict(X), np.clip(free.predict(X), lo, hi))
