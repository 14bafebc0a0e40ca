"""Every library behind the one interface: it learns, its staged predictions end
where predict_proba is, it saves and loads in its native format without
pickle, it exports to ONNX with the shared layout and the same probabilities,
and the same seed gives the same model."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import pytest

from contactguard.errors import ModelError
from contactguard.artifact import ModelMetadata, write_model
from contactguard.learners import LIBRARIES, build, get_learner
from contactguard.training import load_native
from contactguard.learners.base import Knobs, feature_fraction, features_per_split
from contactguard.learners.onnx_export import check_parity, onnx_proba

KNOBS = Knobs(n_estimators=20, max_depth=3, learning_rate=0.3, max_features="log2", subsample=0.5)
NATIVE_SUFFIX = {"sklearn_gbm": ".skops", "sklearn_hist": ".skops", "xgboost": ".ubj", "lightgbm": ".txt"}


def _split(xy):
    X, y, _ = xy
    test = np.random.default_rng(0).random(len(y)) < 0.3
    return X[~test], y[~test], X[test], y[test]


@pytest.mark.parametrize("library", LIBRARIES)
def test_learner_learns_and_stages_end_at_its_prediction(library: str, xy) -> None:
    Xtr, ytr, Xte, yte = _split(xy)
    learner = build(library, KNOBS, seed=1, n_threads=1).fit(Xtr, ytr)
    p = learner.predict_proba(Xte)
    assert p.shape == (len(Xte),) and p.dtype == np.float64
    assert ((p >= 0) & (p <= 1)).all()
    # free motion and contact are separable well above the base rate
    assert np.mean((p >= 0.5) == yte) > max(yte.mean(), 1 - yte.mean()) + 0.05
    stages = list(learner.staged_predict_proba(Xte))
    assert len(stages) == KNOBS.n_estimators
    np.testing.assert_allclose(stages[-1], p, atol=1e-5)
    # the curve moves: the first iteration is not the final model
    assert np.abs(stages[0] - p).max() > 1e-3


@pytest.mark.parametrize("library", LIBRARIES)
def test_native_save_load_and_onnx_agree(library: str, xy, tmp_path: Path) -> None:
    X, y, _ = xy
    learner = build(library, KNOBS, seed=1, n_threads=1).fit(X, y)
    path = learner.save(tmp_path)
    assert path.suffix == NATIVE_SUFFIX[library]
    assert not path.read_bytes().startswith(b"\x80")  # not a pickle stream
    loaded = get_learner(library).load(path, knobs=KNOBS)
    np.testing.assert_array_equal(loaded.predict_proba(X), learner.predict_proba(X))

    model = learner.to_onnx()
    (inp,) = model.graph.input
    assert inp.name == "input" and inp.type.tensor_type.elem_type == onnx.TensorProto.FLOAT
    assert [d.dim_value for d in inp.type.tensor_type.shape.dim][1] == X.shape[1]
    outputs = {o.name: o for o in model.graph.output}
    assert set(outputs) == {"label", "probabilities"}
    probs = outputs["probabilities"].type.tensor_type
    assert probs.elem_type == onnx.TensorProto.FLOAT and probs.shape.dim[1].dim_value == 2
    assert check_parity(library, learner.predict_proba(X), onnx_proba(model, X)) <= 1e-5


@pytest.mark.parametrize("library", LIBRARIES)
def test_same_seed_same_model_other_seed_other_model(library: str, xy) -> None:
    X, y, _ = xy
    a = build(library, KNOBS, seed=5, n_threads=1).fit(X, y).predict_proba(X)
    b = build(library, KNOBS, seed=5, n_threads=1).fit(X, y).predict_proba(X)
    np.testing.assert_array_equal(a, b)
    c = build(library, KNOBS, seed=6, n_threads=1).fit(X, y).predict_proba(X)
    assert np.abs(a - c).max() > 1e-6  # the seed drives column and row sampling


def test_log2_means_the_same_number_of_columns_in_every_library() -> None:
    assert features_per_split("log2", 9) == 3 and features_per_split("log2", 12) == 3
    assert features_per_split("all", 12) == 12 and feature_fraction("all", 12) == 1.0
    f = feature_fraction("log2", 12)
    # sklearn hist floors, XGBoost and LightGBM round: all must land on 3 of 12
    assert int(f * 12) == 3 and round(f * 12) == 3
    native = {lib: build(lib, KNOBS).native_params(12) for lib in LIBRARIES}
    assert native["sklearn_gbm"]["max_features"] == "log2" and native["sklearn_gbm"]["subsample"] == 0.5
    assert native["sklearn_hist"]["max_features"] == f and native["sklearn_hist"]["max_leaf_nodes"] == 8
    assert native["sklearn_hist"]["early_stopping"] is False
    assert native["xgboost"]["colsample_bynode"] == f and native["xgboost"]["subsample"] == 0.5
    lgb = native["lightgbm"]
    assert lgb["feature_fraction_bynode"] == f and lgb["bagging_fraction"] == 0.5 and lgb["bagging_freq"] == 1
    assert lgb["deterministic"] and lgb["force_col_wise"] and lgb["num_leaves"] == 8
    assert build("lightgbm", KNOBS.replace(subsample=1.0)).native_params(12)["bagging_freq"] == 0


def test_bad_knobs_and_one_class_data_are_refused(xy) -> None:
    X, y, _ = xy
    with pytest.raises(ModelError, match="max_features"):
        Knobs(max_features="sqrt")  # type: ignore[arg-type]
    with pytest.raises(ModelError, match="subsample"):
        Knobs(subsample=0.0)
    with pytest.raises(ModelError, match="one class"):
        build("xgboost", KNOBS).fit(X, np.zeros(len(X)))
    learner = build("lightgbm", KNOBS).fit(X, y)
    with pytest.raises(ModelError, match="takes 12 features, got 11"):
        learner.predict_proba(X[:, :11])


def test_parity_check_names_the_library() -> None:
    with pytest.raises(ModelError, match="xgboost: ONNX probabilities differ"):
        check_parity("xgboost", np.array([0.5, 0.5]), np.array([0.5, 0.5001]))


def _model_dir(tmp_path: Path, library: str, xy) -> Path:
    X, y, _ = xy
    learner = build(library, KNOBS, seed=1).fit(X, y)
    meta = ModelMetadata(library=library, feature_columns=[f"c{i}" for i in range(X.shape[1])], params=KNOBS.to_dict())
    d = tmp_path / library
    write_model(d, learner.to_onnx().SerializeToString(), meta, native=learner.save)
    return d


def test_load_model_reads_a_model_folder(tmp_path: Path, xy) -> None:
    X, y, _ = xy
    d = _model_dir(tmp_path, "lightgbm", xy)
    model = load_native(d)
    assert model.library == "lightgbm"
    expected = build("lightgbm", KNOBS, seed=1).fit(X, y).predict_proba(X)
    np.testing.assert_array_equal(model.predict_proba(X), expected)


def test_load_model_errors_name_the_file(tmp_path: Path, xy) -> None:
    with pytest.raises(ModelError, match=r"metadata\.json: not found"):
        load_native(tmp_path)
    d = _model_dir(tmp_path, "sklearn_hist", xy)
    meta = json.loads((d / "metadata.json").read_text())
    meta["feature_columns"] = meta["feature_columns"][:3]
    (d / "metadata.json").write_text(json.dumps(meta))
    with pytest.raises(ModelError, match="takes 12 features but metadata.json lists 3"):
        load_native(d)
    (d / "model.skops").write_bytes(b"not a zip")
    with pytest.raises(ModelError, match="model.skops: not a readable skops file"):
        load_native(d)


def test_float32_floor_keeps_every_comparison() -> None:
    from contactguard.learners.onnx_export import floor_to_float32

    a = np.float32(1550.0)
    b = np.nextafter(a, np.float32(np.inf))
    for lo, hi in ((a, b), (b, np.nextafter(b, np.float32(np.inf)))):
        t = (float(lo) + float(hi)) / 2  # a split between two neighbouring float32 values
        f = floor_to_float32(t)
        assert float(np.float32(f)) == f  # stored exactly in ONNX
        for x in (lo, hi):
            assert (float(x) <= t) == (float(x) <= f)


@pytest.mark.parametrize("library", LIBRARIES)
def test_onnx_agrees_when_splits_fall_between_neighbouring_float32_values(library: str) -> None:
    # wavelengths near 1550 nm step by one float32 ulp: a double split
    # threshold halfway between two of them rounds up in float32 for half of
    # them, which sent those rows the other way in ONNX before the fix
    rng = np.random.default_rng(0)
    steps = rng.integers(0, 64, size=(2000, 3))
    X = np.empty(steps.shape, dtype=np.float32)
    for j in range(3):
        col = np.full(64, 1550.0, dtype=np.float32)
        for k in range(1, 64):
            col[k] = np.nextafter(col[k - 1], np.float32(np.inf))
        X[:, j] = col[steps[:, j]]
    y = ((steps[:, 0] % 7 < 3) ^ (steps[:, 1] % 5 < 2)).astype(int)
    learner = build(library, Knobs(n_estimators=30, max_depth=4, learning_rate=0.5), seed=0).fit(X, y)
    assert check_parity(library, learner.predict_proba(X), onnx_proba(learner.to_onnx(), X)) <= 1e-5


@pytest.mark.parametrize("library", ["sklearn_hist", "xgboost", "lightgbm"])
def test_many_fast_rounds_on_nearly_separable_data_do_not_diverge(library: str) -> None:
    """The paper's grid goes to 500 trees at learning rate 1. Once most samples
    are classified with near certainty their hessians vanish; without leaf
    regularisation the Newton step explodes (sklearn's HistGradientBoosting
    with its default l2_regularization=0 gave 88 % held-out accuracy here,
    98 % with 1)."""
    from contactguard.tuning.data import from_frame
    from support.tuning import make_offline

    data = from_frame(*make_offline(n_placements=4, duration_s=20.0, seed=3))
    X, y = data.X, data.y
    knobs = Knobs(n_estimators=300, max_depth=3, learning_rate=1.0, max_features="all", subsample=1.0)
    learner = build(library, knobs, seed=0, n_threads=1).fit(X[::2], y[::2])
    accuracy = np.mean((learner.predict_proba(X[1::2]) >= 0.5) == y[1::2])
    assert accuracy > 0.95


def test_a_square_root_target_refuses_a_negative_label_in_one_line() -> None:
    from contactguard.learners.base import Knobs
    from contactguard.learners.regressor import Regressor

    X = np.random.default_rng(0).normal(size=(50, 3))
    y = np.abs(X[:, 0])
    y[7] = -0.25
    with pytest.raises(ModelError, match=r"labels >= 0, row 7 is -0.25; .*force_transform: none") as err:
        Regressor("lightgbm", Knobs(n_estimators=5, max_depth=2, learning_rate=0.3), transform="sqrt").fit(X, y)
    assert "\n" not in str(err.value)
