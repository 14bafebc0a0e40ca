"""The single-row predictors give the probabilities of batch prediction, and
the selection falls back to ONNX Runtime where a faster one cannot be trusted."""

from __future__ import annotations

import numpy as np
import onnx
import pytest
from onnx import helper

from contactguard.dataset.features import make_transform
from contactguard.errors import ModelError
from contactguard.learners.onnx_export import sklearn_to_onnx
from contactguard.online.predictor import (
    NumbaCompleteForestPredictor,
    NumbaNodeForestPredictor,
    NumpyForestPredictor,
    OrtPredictor,
    parse_forest,
    probe_inputs,
    select_predictor,
)
from online.conftest import TinyModel, export_onnx, session


def _rows(tiny_model: TinyModel) -> np.ndarray:
    s = session(seed=11)
    return make_transform(tiny_model.spec, tiny_model.channel_names)(s.fbg[tiny_model.channel_names].to_numpy())


def _single(pred, rows: np.ndarray) -> np.ndarray:  # noqa: ANN001
    out = []
    for r in rows:
        pred.x[:] = r
        out.append(pred.predict())
    return np.asarray(out)


@pytest.mark.parametrize("mode", ["run", "ortvalue", "iobinding"])
def test_onnxruntime_single_row_matches_sklearn(tiny_model: TinyModel, mode: str) -> None:
    rows = _rows(tiny_model)
    pred = OrtPredictor(tiny_model.onnx_bytes, rows.shape[1], mode=mode)
    np.testing.assert_allclose(_single(pred, rows), tiny_model.clf.predict_proba(rows)[:, 1], atol=1e-5)


@pytest.mark.parametrize("cls", [NumbaNodeForestPredictor, NumbaCompleteForestPredictor, NumpyForestPredictor])
def test_tree_walks_match_onnxruntime_and_sklearn(tiny_model: TinyModel, cls) -> None:  # noqa: ANN001
    rows = _rows(tiny_model)
    forest = parse_forest(tiny_model.onnx_bytes)
    pred = cls(forest)
    ort_p = OrtPredictor(tiny_model.onnx_bytes, rows.shape[1]).predict_batch(rows)
    got = _single(pred, rows)
    assert np.abs(got - ort_p).max() <= 1e-6
    assert np.abs(got - tiny_model.clf.predict_proba(rows)[:, 1]).max() <= 1e-6
    probes = probe_inputs(forest)
    assert np.abs(_single(pred, probes) - OrtPredictor(tiny_model.onnx_bytes, rows.shape[1]).predict_batch(probes)).max() <= 1e-6


def test_auto_picks_the_fastest_trusted_predictor_for_a_tree_ensemble(tiny_model: TinyModel) -> None:
    sel = select_predictor(tiny_model.onnx_bytes, len(_rows(tiny_model)[0]))
    # every candidate was timed against the others, ONNX Runtime included
    timing = next(n for n in sel.notes if "median" in n)
    assert sel.predictor.name.startswith("numba-"), sel.notes
    for other in ("numpy", "onnxruntime-run"):
        assert other in timing, sel.notes


def test_the_jit_is_paid_at_load_not_on_the_first_sample(tiny_model: TinyModel) -> None:
    """Given a freshly selected predictor, when the first sample arrives, then
    its prediction takes a loop period's fraction, not a compilation."""
    import time

    rows = _rows(tiny_model)
    for choice in ("auto", "numba"):
        sel = select_predictor(tiny_model.onnx_bytes, rows.shape[1], choice)
        sel.predictor.x[:] = rows[0]
        t0 = time.perf_counter()
        sel.predictor.predict()
        assert time.perf_counter() - t0 < 1e-3  # a compile takes 100s of ms


def test_no_native_code_is_written_beside_the_model(tiny_model: TinyModel, tmp_path) -> None:  # noqa: ANN001
    """The model folder stays data only: loading a predictor adds nothing to it."""
    import shutil

    folder = tmp_path / "model"
    shutil.copytree(tiny_model.folder, folder)
    before = sorted(p.name for p in folder.iterdir())
    select_predictor((folder / "model.onnx").read_bytes(), len(_rows(tiny_model)[0]), "numba")
    assert sorted(p.name for p in folder.iterdir()) == before


def test_uneven_trees_padded_to_complete_ones_give_the_same_sums() -> None:
    """LightGBM grows leaf-wise: leaves sit at many depths. Padded into
    complete trees, the walk must still reach the same leaf values, bit for
    bit with the node walk, NaN and exact thresholds included."""
    import lightgbm as lgb
    import onnxmltools
    from onnxmltools.convert.common.data_types import FloatTensorType

    rng = np.random.default_rng(3)
    x = rng.normal(size=(3000, 5)).astype(np.float32)
    y = ((x[:, 0] + 0.5 * x[:, 1] ** 2 + 0.3 * rng.normal(size=3000)) > 0.4).astype(int)
    booster = lgb.train(
        {"objective": "binary", "num_leaves": 12, "max_depth": 6, "min_data_in_leaf": 5, "verbose": -1, "num_threads": 1, "deterministic": True},
        lgb.Dataset(x, y), num_boost_round=40,
    )
    onx = onnxmltools.convert_lightgbm(booster, initial_types=[("input", FloatTensorType([None, 5]))], zipmap=False)
    data = onx.SerializeToString()
    forest = parse_forest(data)
    inner = forest.nodes["feature"] >= 0
    leaf_depths = set()
    for root in forest.roots.tolist():  # the trees really are uneven
        stack = [(root, 0)]
        while stack:
            node, d = stack.pop()
            if not inner[node]:
                leaf_depths.add(d)
            else:
                stack += [(int(forest.nodes["true_child"][node]), d + 1), (int(forest.nodes["false_child"][node]), d + 1)]
    assert len(leaf_depths) >= 3, leaf_depths
    rows = np.vstack([probe_inputs(forest), x[:300], np.full((1, 5), np.nan, dtype=np.float32)])
    complete, nodes = NumbaCompleteForestPredictor(forest), NumbaNodeForestPredictor(forest)
    got = _single(complete, rows)
    assert np.array_equal(got, _single(nodes, rows))
    ref = OrtPredictor(data, 5).predict_batch(rows[:-1])
    assert np.abs(got[:-1] - ref).max() <= 1e-6
    assert np.abs(got[len(rows) - 301:-1] - booster.predict(x[:300])).max() <= 1e-5


def test_large_leaf_values_are_summed_as_onnxruntime_sums_them() -> None:
    """HistGradientBoosting's leaves carry values of several units: summed in
    float64 the pipeline's model missed ONNX Runtime by 4e-6 (and was refused);
    summed as ONNX Runtime sums them (float32, in tree order, base last) the
    walks give its probabilities to the bit."""
    from sklearn.ensemble import HistGradientBoostingClassifier

    rng = np.random.default_rng(7)
    x = rng.normal(size=(4000, 6)).astype(np.float32)
    y = (x[:, 0] - x[:, 1] * x[:, 2] > 0.2).astype(int)
    clf = HistGradientBoostingClassifier(max_iter=50, max_depth=5, learning_rate=1.0, random_state=0).fit(x, y)
    data = sklearn_to_onnx(clf, 6).SerializeToString()  # as the train stage exports it
    forest = parse_forest(data)
    assert np.abs(forest.value).max() > 2.0  # the leaves really are large
    rows = np.vstack([probe_inputs(forest), x[:1000]])
    ref = OrtPredictor(data, 6).predict_batch(rows)
    for cls in (NumbaCompleteForestPredictor, NumbaNodeForestPredictor):
        got = _single(cls(forest), rows)
        assert np.abs(got - ref).max() <= 1.2e-7  # one float32 step at most
        # float64 sums round elsewhere and match almost no row to the bit; the
        # rare miss left is exp's last bit in another libm
        assert (got == ref).mean() >= 0.99
    # and the selection trusts them (it raises where no walk is within 1e-6)
    assert select_predictor(data, 6, "numba").predictor.name.startswith("numba-")


def _rewrite_modes(onnx_bytes: bytes, mode: bytes, swap: bool) -> bytes:
    """The same trees with BRANCH_LEQ rewritten as ``mode`` (children swapped if ``swap``)."""
    model = onnx.load_from_string(onnx_bytes)
    node = next(n for n in model.graph.node if n.op_type == "TreeEnsembleClassifier")
    a = {x.name: helper.get_attribute_value(x) for x in node.attribute}
    modes = [mode if m == b"BRANCH_LEQ" else m for m in a["nodes_modes"]]
    t, f = a["nodes_truenodeids"], a["nodes_falsenodeids"]
    if swap:
        t, f = f, t
    for name, value in (("nodes_modes", modes), ("nodes_truenodeids", t), ("nodes_falsenodeids", f)):
        attr = next(x for x in node.attribute if x.name == name)
        attr.CopyFrom(helper.make_attribute(name, value))
    return model.SerializeToString()


@pytest.mark.parametrize(
    ("mode", "swap", "same_as_leq"),
    [(b"BRANCH_GT", True, True), (b"BRANCH_LT", False, False), (b"BRANCH_GTE", True, False)],
)
def test_other_split_modes_are_reproduced_exactly(tiny_model: TinyModel, mode: bytes, swap: bool, same_as_leq: bool) -> None:
    other = _rewrite_modes(tiny_model.onnx_bytes, mode, swap)
    rows = probe_inputs(parse_forest(tiny_model.onnx_bytes))
    ref = OrtPredictor(other, rows.shape[1]).predict_batch(rows)
    leq = OrtPredictor(tiny_model.onnx_bytes, rows.shape[1]).predict_batch(rows)
    # the probes sit exactly on thresholds too, where < and <= part ways
    assert (np.abs(ref - leq).max() < 1e-9) == same_as_leq
    for cls in (NumbaNodeForestPredictor, NumbaCompleteForestPredictor):
        assert np.abs(_single(cls(parse_forest(other)), rows) - ref).max() <= 1e-6


def test_a_model_that_is_not_a_tree_ensemble_falls_back_to_onnxruntime() -> None:
    from sklearn.linear_model import LogisticRegression

    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 4))
    clf = LogisticRegression().fit(x, x[:, 0] > 0)
    data = export_onnx(clf, 4)
    sel = select_predictor(data, 4)
    assert sel.predictor.name == "onnxruntime-run"
    assert any("not used" in n for n in sel.notes)
    sel.predictor.x[:] = x[0]
    assert abs(sel.predictor.predict() - clf.predict_proba(x[:1])[0, 1]) < 1e-5
    for choice in ("numba", "numpy"):
        with pytest.raises(ModelError, match=f"runner.predictor={choice} is not possible"):
            select_predictor(data, 4, choice)


def test_wrong_feature_count_is_refused(tiny_model: TinyModel) -> None:
    with pytest.raises(ModelError, match="expected"):
        OrtPredictor(tiny_model.onnx_bytes, 3)


def _lightgbm_onnx(scale: float | None = None) -> tuple[bytes, np.ndarray]:
    import lightgbm as lgb
    import onnxmltools
    from onnx import numpy_helper
    from onnxmltools.convert.common.data_types import FloatTensorType

    rng = np.random.default_rng(5)
    x = rng.normal(size=(800, 3)).astype(np.float32)
    y = (x[:, 0] + 0.3 * rng.normal(size=800) > 0).astype(int)
    booster = lgb.train({"objective": "binary", "num_leaves": 6, "verbose": -1, "num_threads": 1}, lgb.Dataset(x, y), num_boost_round=10)
    onx = onnxmltools.convert_lightgbm(booster, initial_types=[("input", FloatTensorType([None, 3]))], zipmap=False)
    if scale is not None:  # the probabilities' "multiply by one" made a real scaling
        for t in onx.graph.initializer:
            if numpy_helper.to_array(t).size == 1:
                t.CopyFrom(numpy_helper.from_array(np.full(numpy_helper.to_array(t).shape, scale, dtype=np.float32), t.name))
    return onx.SerializeToString(), x


def test_lightgbm_graphs_get_the_numba_walk_unless_the_output_is_altered() -> None:
    data, x = _lightgbm_onnx()
    sel = select_predictor(data, 3, "numba")
    assert sel.predictor.name.startswith("numba-"), sel.notes
    ref = OrtPredictor(data, 3).predict_batch(x[:50])
    assert np.abs(_single(sel.predictor, x[:50]) - ref).max() <= 1e-6
    scaled, _ = _lightgbm_onnx(scale=0.5)
    sel = select_predictor(scaled, 3)
    assert sel.predictor.name == "onnxruntime-run"
    assert any("passed through unchanged" in n for n in sel.notes), sel.notes


@pytest.mark.parametrize("baseline", [False, True, "alone", "magnitude", "magnitude alone"])
@pytest.mark.parametrize("transform", ["none", "sqrt"])
@pytest.mark.parametrize("library", ["sklearn_gbm", "sklearn_hist", "xgboost", "lightgbm"])
def test_regressor_walk_reproduces_onnx_runtime_for_every_library(library: str, transform: str, baseline: bool | str) -> None:
    """The runner's numba walk of a location regressor inside the classifier's
    model.onnx gives ONNX Runtime's value on rows it has never seen; for a
    square-root target (a force), the square of its clipped sum as the graph
    does; with a profile baseline (columns 1-6 as the residuals), the trees'
    sum plus the baseline as the graph adds them; the baseline alone (no trees:
    one leaf of 0, what train ships when the trees do not earn their place);
    the force's baseline, its terms times a power of the residuals' magnitude."""
    from contactguard.learners import build
    from contactguard.learners.base import Knobs
    from contactguard.learners.baseline import ProfileBaseline
    from contactguard.learners.regressor import Regressor, merge_outputs, onnx_values
    from contactguard.online.predictor import select_regressor

    rng = np.random.default_rng(4)
    X = rng.normal(size=(1500, 7)).astype(np.float32) * np.float32([1, 300, 40, 200, 30, 100, 20])
    knobs = Knobs(n_estimators=40, max_depth=4, learning_rate=0.3)
    clf = build(library, knobs).fit(X, (X[:, 2] > 0).astype(int))
    power = (0.5 if transform == "sqrt" else 1.0) if str(baseline).startswith("magnitude") else 0.0
    base = ProfileBaseline(range(1, 7), degree=2 if power else 3, power=power) if baseline else None
    alone = str(baseline).endswith("alone")
    reg = Regressor(library, knobs, transform=transform, baseline=base, trees=not alone).fit(X, 20.0 + 6.0 * np.tanh(X[:, 0]) + X[:, 1] / 300)
    onnx_bytes = merge_outputs(clf.to_onnx(), {"location": reg.to_onnx("location")}).SerializeToString()
    x = np.zeros(7, np.float32)
    walk, note = select_regressor(onnx_bytes, "location", x)
    assert note.startswith("location: numba-") and (", squared" in note) == (transform == "sqrt"), note
    assert ("with its baseline" in note) == bool(baseline), note
    assert ("1 trees, depth 0" in note) == alone, note
    rows = rng.normal(size=(300, 7)).astype(np.float32) * np.float32([1, 300, 40, 200, 30, 100, 20])
    want = onnx_values(onnx_bytes, rows, "location")
    got = np.empty(len(rows))
    for i, row in enumerate(rows):
        x[:] = row
        got[i] = walk.predict()
    assert np.abs(got - want).max() <= 1e-6 * np.abs(want).max()


@pytest.mark.parametrize("library", ["sklearn_gbm", "sklearn_hist", "xgboost", "lightgbm"])
def test_a_location_clipped_to_its_labels_span_is_walked_as_the_graph_clips_it(library: str) -> None:
    """The location clipped to the span of the labels it was fitted on (its
    trees on a profile baseline, or the baseline alone): contacts whose
    profile is unlike any it was fitted on are held at the span's end, and the
    runner's walk gives ONNX Runtime's value exactly; a Clip whose ends are
    not constants falls back to ONNX Runtime."""
    from learners.test_baseline import contacts
    from onnx import helper

    from contactguard.learners import build
    from contactguard.learners.base import Knobs
    from contactguard.learners.baseline import ProfileBaseline
    from contactguard.learners.regressor import Regressor, merge_outputs, onnx_values
    from contactguard.online.predictor import select_regressor

    X, y = contacts(np.array([12.0, 24.0, 35.0]), seed=8)
    unseen, _ = contacts(np.array([18.0, 30.0]), seed=9)
    odd = unseen[:150].copy()
    odd[:, 1:3] *= -3.0  # the proximal node bent against the others
    rows = np.vstack([unseen[150:300], odd])
    knobs = Knobs(n_estimators=40, max_depth=4, learning_rate=0.3)
    clf = build(library, knobs).fit(X, (X[:, 0] > 0).astype(int))
    for trees in (True, False):
        reg = Regressor(library, knobs, baseline=ProfileBaseline(range(1, 7)), trees=trees, clip=True).fit(X, y)
        lo, hi = reg.span  # type: ignore[misc]
        assert (lo, hi) == (float(np.float32(y.min())), float(np.float32(y.max())))
        model = merge_outputs(clf.to_onnx(), {"location": reg.to_onnx("location")})
        want = onnx_values(model, rows, "location")
        assert np.abs(want - reg.predict(rows)).max() <= 1e-3
        assert lo <= want.min() and want.max() <= hi and (want == lo).sum() > 50
        x = np.zeros(7, np.float32)
        walk, note = select_regressor(model.SerializeToString(), "location", x)
        assert note.startswith("location: numba-") and note.count(", clipped") == 1, note
        got = np.empty(len(rows))
        for i, row in enumerate(rows):
            x[:] = row
            got[i] = walk.predict()
        assert np.array_equal(got, want)
    # the high end computed from the input, not a constant: not what learners.regressor writes
    g = model.graph
    clip = next(n for n in g.node if n.op_type == "Clip")
    g.node.insert(0, helper.make_node("ReduceMax", ["input"], ["computed_hi"], keepdims=0))
    clip.input[2] = "computed_hi"
    walk, note = select_regressor(model.SerializeToString(), "location", np.zeros(7, np.float32))
    assert walk.name == "onnxruntime" and "Clip" in note, note
