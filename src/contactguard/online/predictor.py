"""Single-row predictors for the online path, all driven by the ONNX model.

Every predictor owns a float32 input buffer ``x`` (shape (F,)): write one
sample's features into it, call ``predict()``, get the collision probability
(float). Nothing is allocated or validated per call.

``OrtPredictor``
    ONNX Runtime, one thread, preallocated input (the reference).
``NumbaCompleteForestPredictor``
    the ONNX tree ensemble padded to complete binary trees of one depth and
    stored level by level, walked by a numba function without a
    data-dependent branch: ``i = 2i + 2 - (x[f] <= t)``.
``NumbaNodeForestPredictor``
    the same trees walked node by node by numba (for trees too deep to pad).
``NumpyForestPredictor``
    the same walk vectorised over trees in numpy.

The walks are numba functions compiled on this machine at load (or read from
numba's cache); the model artifact stays the ONNX file, data only, and no C
compiler is needed. :func:`select_predictor` keeps the fastest candidate that
reproduces ONNX Runtime within 1e-6 on probe inputs built from the trees' own
thresholds (exact threshold values included, so ``<`` against ``<=`` is
exercised); figures are in docs/online.md and benchmarks/bench_runner.py.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numba import njit

from contactguard.artifact import PROBABILITIES, session
from contactguard.errors import ModelError

MATCH_TOLERANCE = 1e-6


class Predictor(Protocol):
    name: str
    x: np.ndarray

    def predict(self) -> float: ...


class Unavailable(Exception):
    """This predictor cannot serve this model here (the reason is the message)."""


# ---------------------------------------------------------------- ONNX Runtime


class OrtPredictor:
    """ONNX Runtime on one preallocated (1, F) float32 input.

    ``mode``: ``run`` (session.run, input fed as a dict), ``ortvalue``
    (run_with_ort_values on an OrtValue sharing the buffer) or ``iobinding``
    (input and output bound once).
    """

    def __init__(self, onnx_bytes: bytes, n_features: int, mode: str = "run") -> None:
        import onnxruntime as ort

        self.session = session(onnx_bytes)
        inputs = self.session.get_inputs()
        outputs = [o.name for o in self.session.get_outputs()]
        if len(inputs) != 1:
            raise ModelError(f"ONNX model has {len(inputs)} inputs; expected one float tensor of {n_features} features")
        if PROBABILITIES not in outputs:
            raise ModelError(f"ONNX model has outputs {outputs}; expected one named {PROBABILITIES!r} (export with zipmap disabled)")
        shape = inputs[0].shape
        if len(shape) != 2 or (isinstance(shape[1], int) and shape[1] != n_features):
            raise ModelError(f"ONNX model input has shape {shape}; expected [N, {n_features}] for the model's feature columns")
        self.name = f"onnxruntime-{mode}"
        self._in = inputs[0].name
        self._x2 = np.zeros((1, n_features), dtype=np.float32)
        self.x = self._x2[0]
        self._names = [PROBABILITIES]
        self._feed = {self._in: self._x2}
        self._mode = mode
        if mode == "ortvalue":
            self._ov = {self._in: ort.OrtValue.ortvalue_from_numpy(self._x2)}
        elif mode == "iobinding":
            self._out = np.zeros((1, 2), dtype=np.float32)
            self._binding = self.session.io_binding()
            self._binding.bind_ortvalue_input(self._in, ort.OrtValue.ortvalue_from_numpy(self._x2))
            self._binding.bind_ortvalue_output(PROBABILITIES, ort.OrtValue.ortvalue_from_numpy(self._out))
            self._run_options = ort.RunOptions()
        elif mode != "run":
            raise ValueError(f"unknown ONNX Runtime mode {mode!r}")

    def predict(self) -> float:
        if self._mode == "run":
            return float(self.session.run(self._names, self._feed)[0][0, 1])
        if self._mode == "ortvalue":
            return float(self.session.run_with_ort_values(self._names, self._ov)[0].numpy()[0, 1])
        self.session.run_with_iobinding(self._binding, self._run_options)
        return float(self._out[0, 1])

    def predict_batch(self, x: np.ndarray) -> np.ndarray:
        """Positive-class probability of each row of ``x`` (shape (n, F)), shape (n,)."""
        out = self.session.run(self._names, {self._in: np.ascontiguousarray(x, dtype=np.float32)})[0]
        return np.asarray(out[:, 1], dtype=np.float64)


# ---------------------------------------------------------------- the tree ensemble

NODE_DTYPE = np.dtype([("feature", "<i4"), ("threshold", "<f4"), ("true_child", "<i4"), ("false_child", "<i4")])


@dataclass
class Forest:
    """A binary tree ensemble in one node array: go to ``true_child`` when
    ``x[feature] <= threshold``; ``feature`` is -1 at a leaf, whose value is
    in ``value``. Score = ``base`` + the sum of the reached leaves; the
    probability is its logistic when ``logistic``."""

    nodes: np.ndarray  # NODE_DTYPE, (N,)
    value: np.ndarray  # float64, (N,)
    roots: np.ndarray  # int32, (T,)
    depth: int
    base: float
    logistic: bool
    n_features: int
    # a regressor whose output is the square of its clipped sum (a square-root
    # target, ``learners.regressor``): max(score, 0) ** 2, in float32
    square: bool = False
    # a regressor whose trees correct a profile baseline (``learners.baseline``):
    # score + float32(the baseline in float64), before any square
    baseline: Baseline | None = None
    # a regressor whose output is clipped to a span (the location's: the labels'
    # span, ``learners.regressor``): float32 (lo, hi), after everything else
    clip: tuple[float, float] | None = None


@dataclass
class Baseline:
    """``learners.baseline.ProfileBaseline`` as its graph holds it: the six
    residual columns, the profile's standardisation, each term's three factors
    (index 3: the constant 1), the terms' weights and the magnitude's power."""

    columns: np.ndarray  # int64 (6,)
    mean: np.ndarray  # float64 (3,)
    scale: np.ndarray  # float64 (3,)
    factors: np.ndarray  # int64 (T, 3)
    coef: np.ndarray  # float64 (T,)
    # each term times (the profile's norm + 1 ppm) ** power; 0: none (the location's)
    power: float = 0.0


def parse_forest(onnx_bytes: bytes) -> Forest:
    """The ensemble of a graph that is one binary ``TreeEnsembleClassifier``
    (plus Identity nodes), as skl2onnx and onnxmltools export boosting models;
    raises :class:`Unavailable` for anything else."""
    import onnx
    from onnx import helper

    model = onnx.load_from_string(onnx_bytes)
    g = model.graph
    trees = [n for n in g.node if n.op_type == "TreeEnsembleClassifier" and n.domain == "ai.onnx.ml"]
    if len(trees) != 1:
        raise Unavailable(f"graph is not a single TreeEnsembleClassifier (nodes: {[n.op_type for n in g.node]})")
    node = trees[0]
    if len(node.output) < 2 or _source_of(g, PROBABILITIES) != node.output[1]:
        raise Unavailable(f"the {PROBABILITIES!r} output is not the tree ensemble's probabilities passed through unchanged")
    if node.input[0] != g.input[0].name:
        raise Unavailable("the tree ensemble does not read the graph input directly")
    a = {attr.name: helper.get_attribute_value(attr) for attr in node.attribute}
    if "nodes_values_as_tensor" in a or "nodes_modes" not in a:
        raise Unavailable("tree thresholds stored as tensors")
    labels = a.get("classlabels_int64s") or a.get("classlabels_strings") or []
    class_ids = np.asarray(a["class_ids"])
    if len(labels) != 2 or len(set(class_ids.tolist())) != 1:
        raise Unavailable("not a binary classifier with one score column")
    post = a.get("post_transform", b"NONE")
    post = post.decode() if isinstance(post, bytes) else str(post)
    if post not in ("LOGISTIC",):
        raise Unavailable(f"post_transform {post} not reproduced")
    base_values = list(a.get("base_values", [0.0]))
    if len(base_values) != 1:
        raise Unavailable(f"{len(base_values)} base values")

    return dataclasses.replace(_forest(a, g), base=float(base_values[0]), logistic=True)


def parse_regressor(onnx_bytes: bytes, output: str) -> Forest:
    """The ``TreeEnsembleRegressor`` whose single target is the graph output
    ``output`` (through Identity nodes), or whose clipped square it is
    (``Mul(Relu(t), Relu(t))``: a square-root target, ``Forest.square``), either
    plus a profile baseline and either clipped to a constant span (``Clip``:
    ``Forest.clip``), as ``learners.regressor`` exports and merges it; raises
    :class:`Unavailable` for anything else."""
    import onnx
    from onnx import helper

    model = onnx.load_from_string(onnx_bytes)
    g = model.graph
    unclipped, span = _clip_of(g, output)
    squared = _square_of(g, unclipped)
    summed = unclipped if squared is None else squared
    trees, baseline = _baseline_of(g, summed)
    source = _source_of(g, trees, "TreeEnsembleRegressor")
    node = next((n for n in g.node if n.op_type == "TreeEnsembleRegressor" and source in n.output), None)
    if node is None:
        raise Unavailable(f"output {output!r} is not a TreeEnsembleRegressor's passed through unchanged")
    if node.input[0] != g.input[0].name:
        raise Unavailable("the regressor does not read the graph input directly")
    a = {attr.name: helper.get_attribute_value(attr) for attr in node.attribute}
    if "nodes_values_as_tensor" in a or "nodes_modes" not in a or int(a.get("n_targets", 1)) != 1:
        raise Unavailable("not a single-target regressor with float thresholds")
    post = a.get("post_transform", b"NONE")
    post = post.decode() if isinstance(post, bytes) else str(post)
    agg = a.get("aggregate_function", b"SUM")
    agg = agg.decode() if isinstance(agg, bytes) else str(agg)
    if post != "NONE" or agg != "SUM":
        raise Unavailable(f"post_transform {post}, aggregate {agg} not reproduced")
    base_values = list(a.get("base_values", [0.0]))
    if len(base_values) != 1:
        raise Unavailable(f"{len(base_values)} base values")
    a["class_treeids"], a["class_nodeids"], a["class_weights"] = a["target_treeids"], a["target_nodeids"], a["target_weights"]
    forest = _forest(a, g)
    return dataclasses.replace(
        forest, base=float(base_values[0]), logistic=False, square=squared is not None, baseline=baseline, clip=span
    )


def _clip_of(g, name: str) -> tuple[str, tuple[float, float] | None]:  # noqa: ANN001 (onnx GraphProto)
    """``(t, (lo, hi))`` where ``name`` = Clip(t, lo, hi) of two float32 scalar
    constants; ``(name, None)`` for any other graph; raises :class:`Unavailable`
    for a Clip of another form."""
    from onnx import numpy_helper

    clip = next((n for n in g.node if name in n.output), None)
    if clip is None or clip.op_type != "Clip":
        return name, None
    init = {t.name: numpy_helper.to_array(t) for t in g.initializer}
    ends = [init.get(i) for i in clip.input[1:]]
    if len(ends) != 2 or any(e is None or e.shape != () or e.dtype != np.float32 for e in ends) or not float(ends[0]) <= float(ends[1]):
        raise Unavailable("the output's Clip does not hold two float32 constant ends, low then high")
    return str(clip.input[0]), (float(ends[0]), float(ends[1]))


def _baseline_of(g, name: str) -> tuple[str, Baseline | None]:  # noqa: ANN001 (onnx GraphProto)
    """``(trees, baseline)`` where ``name`` = Add(trees, the profile baseline's
    value) as ``learners.baseline`` writes it (with or without its magnitude's
    power); ``(name, None)`` for any other graph; raises :class:`Unavailable`
    for a baseline of another shape."""
    from onnx import numpy_helper

    from contactguard.learners.baseline import NODES, OPS, OPS_WEIGHTED, POWERS

    producer = {out: n for n in g.node for out in n.output}
    add = producer.get(name)
    if add is None or add.op_type != "Add" or len(add.input) != 2:
        return name, None
    cast = producer.get(add.input[1])
    if cast is None or cast.op_type != "Cast":
        return name, None
    order = {id(n): i for i, n in enumerate(g.node)}
    seen: dict[int, object] = {}
    stack = [cast]
    while stack:
        n = stack.pop()
        if id(n) in seen:
            continue
        seen[id(n)] = n
        stack += [producer[i] for i in n.input if i in producer]
    nodes = sorted(seen.values(), key=lambda n: order[id(n)])
    ops = tuple(n.op_type for n in nodes)  # type: ignore[attr-defined]
    if ops not in (OPS, OPS_WEIGHTED) or nodes[0].input[0] != g.input[0].name:  # type: ignore[attr-defined]
        raise Unavailable("the profile baseline's graph is not the one learners.baseline writes")
    weighted = ops == OPS_WEIGHTED
    init = {t.name: numpy_helper.to_array(t) for t in g.initializer}
    # each node's tensor inputs: the previous nodes' outputs (by position) or constants
    out_at = {str(o): k for k, n in enumerate(nodes) for o in n.output}  # type: ignore[attr-defined]
    wiring = {
        1: [0], 2: [1], 3: [1], 4: [2], 5: [3], 6: [4, 4], 7: [5, 5], 8: [6, 7], 9: [8], 10: [9], 11: [4, 10], 12: [5, 10], 13: [2, 11],
        14: [3, 12], 15: [13, 14], 16: [15, 15], 17: [16], 18: [17], 19: [18], 20: [15, 19], 21: [20], 22: [21], 23: [22], 24: [23],
        25: [23], 26: [23], 27: [24, 25], 28: [27, 26],
    }
    # the value: MatMul(terms, coef), or MatMul(terms * Pow(norm + 1, power), coef); then Cast
    wiring |= {29: [19], 30: [28, 29], 31: [30], 32: [31]} if weighted else {29: [28], 30: [29]}
    value = 31 if weighted else 29
    try:
        if any([out_at.get(str(i)) for i in nodes[k].input if str(i) in out_at] != want for k, want in wiring.items()):  # type: ignore[attr-defined]
            raise Unavailable("the profile baseline's nodes are not wired as learners.baseline writes them")

        def const(k: int, j: int = 1) -> np.ndarray:
            return np.asarray(init[nodes[k].input[j]])  # type: ignore[attr-defined]

        expected = {
            2: np.arange(0, 2 * NODES, 2), 3: np.arange(1, 2 * NODES, 2), 4: np.ones((NODES, 1)), 5: np.ones((NODES, 1)),
            10: np.ones(1), 17: np.ones((NODES, 1)), 19: np.ones(1), 23: np.asarray([0, 0, 0, 1]),
        }
        if any(not np.array_equal(const(k), v) for k, v in expected.items()) or const(23, 2).shape != () or float(const(23, 2)) != 1.0:
            raise Unavailable("the profile baseline's constants are not the ones learners.baseline writes")
        columns, mean, scale, coef = const(0), const(21), const(22), const(value)
        factors = np.stack([const(24), const(25), const(26)], axis=1)
        power = const(29) if weighted else np.asarray(0.0)
    except KeyError as missing:
        raise Unavailable(f"the profile baseline reads {missing} as a computed value, not a constant") from None
    n_in = _input_width(g)
    if (
        columns.shape != (2 * NODES,) or (n_in is not None and not 0 <= columns.min() <= columns.max() < n_in)
        or mean.shape != (NODES,) or scale.shape != (NODES,) or factors.ndim != 2 or factors.shape[1] != 3
        or not 0 <= factors.min() <= factors.max() <= NODES or coef.shape != (len(factors), 1)
        or power.shape != () or float(power) not in POWERS or (weighted and float(power) == 0.0)
    ):
        raise Unavailable("the profile baseline's constants have other shapes than learners.baseline writes")
    return str(add.input[0]), Baseline(
        columns.astype(np.int64), mean.astype(np.float64), scale.astype(np.float64), factors.astype(np.int64),
        coef.reshape(-1).astype(np.float64), float(power),
    )


def _input_width(g) -> int | None:  # noqa: ANN001 (onnx GraphProto)
    shape = g.input[0].type.tensor_type.shape.dim
    return int(shape[1].dim_value) if len(shape) == 2 and shape[1].dim_value else None


def _square_of(g, name: str) -> str | None:  # noqa: ANN001 (onnx GraphProto)
    """``t`` where ``name`` = Mul(r, r) and r = Relu(t); None for any other graph."""
    producer = {out: n for n in g.node for out in n.output}
    mul = producer.get(name)
    if mul is None or mul.op_type != "Mul" or len(mul.input) != 2 or mul.input[0] != mul.input[1]:
        return None
    relu = producer.get(mul.input[0])
    if relu is None or relu.op_type != "Relu":
        return None
    return str(relu.input[0])


def _forest(a: dict, g) -> Forest:  # noqa: ANN001 (onnx GraphProto)
    """The node arrays of a tree ensemble's attributes ``a`` (leaf weights in ``class_*``)."""
    tid = np.asarray(a["nodes_treeids"], dtype=np.int64)
    nid = np.asarray(a["nodes_nodeids"], dtype=np.int64)
    modes = [m.decode() if isinstance(m, bytes) else str(m) for m in a["nodes_modes"]]
    feat = np.asarray(a["nodes_featureids"], dtype=np.int64)
    thr = np.asarray(a["nodes_values"], dtype=np.float32)
    tnode = np.asarray(a["nodes_truenodeids"], dtype=np.int64)
    fnode = np.asarray(a["nodes_falsenodeids"], dtype=np.int64)
    index = {(t, n): i for i, (t, n) in enumerate(zip(tid.tolist(), nid.tolist(), strict=True))}
    n = len(tid)
    nodes = np.zeros(n, dtype=NODE_DTYPE)
    for i, mode in enumerate(modes):
        if mode == "LEAF":
            nodes[i] = (-1, np.inf, i, i)
            continue
        t_child, f_child = index[(int(tid[i]), int(tnode[i]))], index[(int(tid[i]), int(fnode[i]))]
        th = thr[i]
        # Everything becomes "x <= threshold": exact in float32 for finite x.
        if mode == "BRANCH_LEQ":
            nodes[i] = (feat[i], th, t_child, f_child)
        elif mode == "BRANCH_LT":  # x < t  <=>  x <= prev(t)
            nodes[i] = (feat[i], np.nextafter(th, np.float32(-np.inf)), t_child, f_child)
        elif mode == "BRANCH_GT":  # x > t  <=>  not x <= t
            nodes[i] = (feat[i], th, f_child, t_child)
        elif mode == "BRANCH_GTE":  # x >= t  <=>  not x <= prev(t)
            nodes[i] = (feat[i], np.nextafter(th, np.float32(-np.inf)), f_child, t_child)
        else:
            raise Unavailable(f"split mode {mode}")
    value = np.zeros(n, dtype=np.float64)
    for t, nd, w in zip(a["class_treeids"], a["class_nodeids"], a["class_weights"], strict=True):
        value[index[(int(t), int(nd))]] += w
    n_trees = int(tid.max()) + 1 if n else 0
    roots = np.asarray([index[(t, 0)] for t in range(n_trees)], dtype=np.int32)
    n_features = _input_width(g) or int(feat.max()) + 1
    return Forest(nodes, value, roots, _depth(nodes, roots), 0.0, False, n_features)


def _source_of(g, name: str, op: str = "TreeEnsembleClassifier") -> str | None:  # noqa: ANN001 (onnx GraphProto)
    """The tensor ``name`` is a copy of: followed back through Identity nodes
    and multiplications by a constant 1 (as onnxmltools writes LightGBM's
    probabilities); None if anything else computes it."""
    from onnx import numpy_helper

    producer = {out: n for n in g.node for out in n.output}
    ones = {t.name for t in g.initializer if numpy_helper.to_array(t).size == 1 and float(numpy_helper.to_array(t).reshape(-1)[0]) == 1.0}
    for n in g.node:  # Constant nodes holding a 1
        if n.op_type == "Constant" and n.attribute and n.attribute[0].name == "value":
            arr = numpy_helper.to_array(n.attribute[0].t)
            if arr.size == 1 and float(arr.reshape(-1)[0]) == 1.0:
                ones.add(n.output[0])
    seen = 0
    while name in producer and seen < len(g.node):
        n, seen = producer[name], seen + 1
        if n.op_type == "Identity":
            name = n.input[0]
        elif n.op_type == "Mul" and len(n.input) == 2 and (n.input[0] in ones) != (n.input[1] in ones):
            name = n.input[1] if n.input[0] in ones else n.input[0]
        else:
            return name if n.op_type == op else None
    return None


def _depth(nodes: np.ndarray, roots: np.ndarray) -> int:
    depth, frontier = 0, roots.astype(np.int64)
    while True:
        inner = frontier[nodes["feature"][frontier] >= 0]
        if inner.size == 0:
            return depth
        frontier = np.concatenate([nodes["true_child"][inner], nodes["false_child"][inner]])
        depth += 1


# ---------------------------------------------------------------- complete trees

SPLIT_DTYPE = np.dtype([("feature", "<i4"), ("threshold", "<f4")])
#: the padded layout is refused above this size (deep trees grow as 2^depth)
COMPLETE_MAX_BYTES = 8 << 20


def complete_layout(forest: Forest, max_bytes: int = COMPLETE_MAX_BYTES) -> tuple[np.ndarray, np.ndarray]:
    """Every tree padded to a complete tree of depth ``forest.depth``, in level
    order: splits (T, 2^D - 1) of SPLIT_DTYPE and leaf values (T, 2^D).

    A leaf above the last level becomes splits whose leaves all carry its
    value, so whichever way they go (NaN included) the sum is unchanged."""
    depth, n_trees = forest.depth, len(forest.roots)
    n_inner, n_leaves = (1 << depth) - 1, 1 << depth
    size = n_trees * (n_inner * SPLIT_DTYPE.itemsize + n_leaves * 8)
    if size > max_bytes:
        raise Unavailable(f"padded to depth {depth} the trees would take {size / 2**20:.1f} MiB")
    feature, threshold = forest.nodes["feature"], forest.nodes["threshold"]
    true_child, false_child = forest.nodes["true_child"], forest.nodes["false_child"]
    splits = np.zeros((n_trees, n_inner), dtype=SPLIT_DTYPE)
    leaves = np.zeros((n_trees, n_leaves), dtype=np.float64)
    for t, root in enumerate(forest.roots.tolist()):
        stack = [(root, 0)]  # (node, level-order position)
        while stack:
            node, pos = stack.pop()
            if pos >= n_inner:
                leaves[t, pos - n_inner] = forest.value[node]
                continue
            if feature[node] < 0:  # a leaf above the last level: pass through
                splits[t, pos] = (0, 0.0)
                stack += [(node, 2 * pos + 1), (node, 2 * pos + 2)]
            else:
                splits[t, pos] = (feature[node], threshold[node])
                stack += [(int(true_child[node]), 2 * pos + 1), (int(false_child[node]), 2 * pos + 2)]
    return splits, leaves


# ---------------------------------------------------------------- numba walks
#
# Compiled by numba (a dependency already) on first use and cached beside this
# module (numba's cache=True, keyed by the source and the CPU); nothing is
# compiled into or shipped with a model: the trees stay arrays read from the
# ONNX file. Each predictor calls its walk once on construction, so the JIT (or
# the cache load) is paid at model load, never on the first sample.
#
# The arithmetic is ONNX Runtime's for float input: leaves summed in float32
# in tree order, the base value added last, and its logistic
# 1 / (1 + exp(-|v|)), mirrored for v < 0, in float32. Summed in float64
# instead, a model with large leaf values (sklearn's HistGradientBoosting)
# differed from ONNX Runtime by 4e-6; this way by at most one float32 step.


@njit(cache=True, nogil=True)
def _logistic32(v):  # noqa: ANN001, ANN202 (numba types)
    e = np.float32(1.0) / (np.float32(1.0) + np.exp(-abs(v)))
    return np.float32(1.0) - e if v < 0 else e


@njit(cache=True, nogil=True)
def _walk_complete(feature, threshold, leaves, depth, base, x):  # noqa: ANN001, ANN202 (numba types)
    """Probability of row ``x`` over complete trees in level order: the
    children of split i are 2i+1 (``x <= threshold``) and 2i+2."""
    return _logistic32(_walk_complete_raw(feature, threshold, leaves, depth, base, x))


@njit(cache=True, nogil=True)
def _walk_nodes(feature, threshold, child, value, roots, base, x):  # noqa: ANN001, ANN202 (numba types)
    """Probability of row ``x`` walking each tree node by node: ``child[i, 0]``
    when ``x[feature[i]] <= threshold[i]``, else ``child[i, 1]``, until a leaf
    (feature -1)."""
    return _logistic32(_walk_nodes_raw(feature, threshold, child, value, roots, base, x))


@njit(cache=True, nogil=True)
def _walk_nodes_raw(feature, threshold, child, value, roots, base, x):  # noqa: ANN001, ANN202 (numba types)
    """Sum of the leaves ``x`` reaches plus base (a regressor's value; :func:`_walk_nodes` is its logistic)."""
    s = np.float32(0.0)
    for t in range(roots.shape[0]):
        i = roots[t]
        f = feature[i]
        while f >= 0:
            i = child[i, 0] if x[f] <= threshold[i] else child[i, 1]
            f = feature[i]
        s += value[i]
    return s + base


@njit(cache=True, nogil=True)
def _walk_complete_raw(feature, threshold, leaves, depth, base, x):  # noqa: ANN001, ANN202 (numba types)
    """Sum of the leaves ``x`` reaches in complete trees plus base (a regressor's value; :func:`_walk_complete` is its logistic)."""
    n_trees, n_inner = feature.shape
    s = np.float32(0.0)
    for t in range(n_trees):
        i = 0
        for _ in range(depth):
            i = 2 * i + 2 - (x[feature[t, i]] <= threshold[t, i])
        s += leaves[t, i - n_inner]
    return s + base


@njit(cache=True, nogil=True)
def _profile_baseline(x, columns, mean, scale, factors, coef, power, z):  # noqa: ANN001, ANN202 (numba types)
    """``learners.baseline``'s value for row ``x``, in float64 as its graph
    computes it (``z``: a scratch buffer of 4, its last entry the constant 1;
    ``power`` > 0: each term times the norm + 1 to it, as the graph's ``Pow``)."""
    tx = np.float64(x[columns[0]]) + np.float64(x[columns[2]]) + np.float64(x[columns[4]])
    ty = np.float64(x[columns[1]]) + np.float64(x[columns[3]]) + np.float64(x[columns[5]])
    tn = np.sqrt(tx * tx + ty * ty) + 1.0
    ux, uy = tx / tn, ty / tn
    ss = 0.0
    for k in range(3):
        p = np.float64(x[columns[2 * k]]) * ux + np.float64(x[columns[2 * k + 1]]) * uy
        z[k] = p
        ss += p * p
    sn = np.sqrt(ss) + 1.0
    for k in range(3):
        z[k] = (z[k] / sn - mean[k]) / scale[k]
    z[3] = 1.0
    w = sn**power if power != 0.0 else 1.0  # times 1 is exact: the location's graph has no Pow
    v = 0.0
    for t in range(coef.shape[0]):
        v += coef[t] * (z[factors[t, 0]] * z[factors[t, 1]] * z[factors[t, 2]] * w)
    return v


class OrtOutput:
    """One output of the model by ONNX Runtime on the buffer ``x`` (the fallback)."""

    name = "onnxruntime"

    def __init__(self, onnx_bytes: bytes, output: str, x: np.ndarray) -> None:
        self.session = session(onnx_bytes)
        self._in = self.session.get_inputs()[0].name
        self._names = [output]
        self.x = x

    def predict(self) -> float:
        return float(self.session.run(self._names, {self._in: self.x.reshape(1, -1)})[0].reshape(-1)[0])


class BaselineOutput:
    """A regressor walk whose trees correct a profile baseline: their float32
    sum plus the baseline cast to float32, added in float32 as the graph's ``Add``."""

    def __init__(self, walk: RegressorCompleteWalk | RegressorWalk, baseline: Baseline) -> None:
        self.walk = walk
        self.name = f"{walk.name}, with its baseline"
        self.x = walk.x
        self._b = baseline
        self._columns = np.ascontiguousarray(baseline.columns, dtype=np.int64)
        self._factors = np.ascontiguousarray(baseline.factors, dtype=np.int64)
        self._z = np.zeros(4)
        self.predict()  # the JIT (or numba's cache load) now

    def predict(self) -> float:
        b = _profile_baseline(self.x, self._columns, self._b.mean, self._b.scale, self._factors, self._b.coef, self._b.power, self._z)
        return float(np.float32(np.float32(self.walk.predict()) + np.float32(b)))


class SquaredOutput:
    """A regressor walk whose output is the square of its clipped sum, as the
    graph's ``Relu`` and ``Mul`` compute it: in float32."""

    def __init__(self, walk: RegressorCompleteWalk | RegressorWalk | BaselineOutput) -> None:
        self.walk = walk
        self.name = f"{walk.name}, squared"
        self.x = walk.x

    def predict(self) -> float:
        v = self.walk.predict()  # a float32 value: its square is exact in float64
        return float(np.float32(v * v)) if v > 0.0 else 0.0  # rounded once, as float32's Mul rounds


class ClippedOutput:
    """A regressor walk whose output is clipped to a span, as the graph's last
    ``Clip`` computes it (float32 ends, a float32 value: exact)."""

    def __init__(self, walk: RegressorCompleteWalk | RegressorWalk | BaselineOutput | SquaredOutput, span: tuple[float, float]) -> None:
        self.walk = walk
        self.name = f"{walk.name}, clipped"
        self.x = walk.x
        self.lo, self.hi = span

    def predict(self) -> float:
        v = self.walk.predict()
        return self.lo if v < self.lo else self.hi if v > self.hi else v


def select_regressor(
    onnx_bytes: bytes, output: str, x: np.ndarray
) -> tuple[RegressorCompleteWalk | RegressorWalk | BaselineOutput | SquaredOutput | ClippedOutput | OrtOutput, str]:
    """The first numba walk of ``output`` (complete trees, then node by node)
    that reproduces ONNX Runtime on probe inputs (within 1e-6 of the value's
    magnitude, float32 rounding), else ONNX Runtime; and a note saying which."""
    ref = OrtOutput(onnx_bytes, output, x)
    try:
        forest = parse_regressor(onnx_bytes, output)
    except Unavailable as why:
        return ref, f"{output}: onnxruntime ({why})"
    rows = probe_inputs(forest)
    saved = x.copy()
    reasons = []
    for make in (RegressorCompleteWalk, RegressorWalk):
        try:
            walk = make(forest, x)
        except Unavailable as why:
            reasons.append(f"{make.name}: {why}")
            continue
        if forest.baseline is not None:
            walk = BaselineOutput(walk, forest.baseline)
        if forest.square:
            walk = SquaredOutput(walk)
        if forest.clip is not None:
            walk = ClippedOutput(walk, forest.clip)
        worst = 0.0
        for row in rows:
            x[:] = row
            a, b = walk.predict(), ref.predict()
            worst = max(worst, abs(a - b) / max(1.0, abs(b)))
        x[:] = saved
        if worst <= MATCH_TOLERANCE:
            return walk, f"{output}: {walk.name} ({len(forest.roots)} trees, depth {forest.depth}; matches onnxruntime within {worst:.1g} relative)"
        reasons.append(f"{make.name} differs by {worst:.2g} relative")
    return ref, f"{output}: onnxruntime ({'; '.join(reasons)})"


class NumbaCompleteForestPredictor:
    """The complete-tree layout of :func:`complete_layout`, walked by numba."""

    name = "numba-complete"

    def __init__(self, forest: Forest, x: np.ndarray | None = None) -> None:
        self.forest = forest
        splits, leaves = complete_layout(forest)
        self._feature = np.ascontiguousarray(splits["feature"], dtype=np.int32)
        self._threshold = np.ascontiguousarray(splits["threshold"], dtype=np.float32)
        self._leaves = np.ascontiguousarray(leaves, dtype=np.float32)
        self._depth = int(forest.depth)
        self._base = np.float32(forest.base)
        # the input buffer: its own, or one it shares (a regressor reads the classifier's)
        self.x = np.zeros(forest.n_features, dtype=np.float32) if x is None else x
        self.predict()  # the JIT (or numba's cache load) now, not on the first sample

    def predict(self) -> float:
        return _walk_complete(self._feature, self._threshold, self._leaves, self._depth, self._base, self.x)  # type: ignore[no-any-return]


class NumbaNodeForestPredictor:
    """The ONNX node arrays walked node by node by numba (any depth)."""

    name = "numba-nodes"

    def __init__(self, forest: Forest, x: np.ndarray | None = None) -> None:
        self.forest = forest
        nodes = forest.nodes
        self._feature = np.ascontiguousarray(nodes["feature"], dtype=np.int32)
        self._threshold = np.ascontiguousarray(nodes["threshold"], dtype=np.float32)
        self._child = np.ascontiguousarray(np.stack([nodes["true_child"], nodes["false_child"]], axis=1), dtype=np.int32)
        self._value = np.ascontiguousarray(forest.value, dtype=np.float32)
        self._roots = np.ascontiguousarray(forest.roots, dtype=np.int32)
        self._base = np.float32(forest.base)
        # the input buffer: its own, or one it shares (a regressor reads the classifier's)
        self.x = np.zeros(forest.n_features, dtype=np.float32) if x is None else x
        self.predict()  # the JIT (or numba's cache load) now, not on the first sample

    def predict(self) -> float:
        return _walk_nodes(self._feature, self._threshold, self._child, self._value, self._roots, self._base, self.x)  # type: ignore[no-any-return]


class RegressorCompleteWalk(NumbaCompleteForestPredictor):
    """A regressor output padded to complete trees (:func:`complete_layout`),
    walked by numba on the classifier predictor's input buffer ``x``: the sum
    of leaves plus base, no logistic."""

    def __init__(self, forest: Forest, x: np.ndarray) -> None:
        super().__init__(forest, x)

    def predict(self) -> float:
        return float(_walk_complete_raw(self._feature, self._threshold, self._leaves, self._depth, self._base, self.x))


class RegressorWalk(NumbaNodeForestPredictor):
    """A regressor output of the model (``parse_regressor``) walked node by node by
    numba on the classifier predictor's input buffer ``x`` (the same features)."""

    def __init__(self, forest: Forest, x: np.ndarray) -> None:
        super().__init__(forest, x)

    def predict(self) -> float:
        return float(_walk_nodes_raw(self._feature, self._threshold, self._child, self._value, self._roots, self._base, self.x))


class NumpyForestPredictor:
    """All trees walked in lockstep, one level per step (depth steps); the
    same float32 arithmetic as the numba walks."""

    name = "numpy"

    def __init__(self, forest: Forest) -> None:
        self.forest = forest
        nodes = forest.nodes
        self._feat = np.where(nodes["feature"] < 0, 0, nodes["feature"]).astype(np.intp)
        self._thr = nodes["threshold"].astype(np.float32)
        # Index 2*i+1 is the true child, 2*i the false child; a leaf loops to itself.
        nxt = np.empty(2 * len(nodes), dtype=np.intp)
        nxt[0::2] = nodes["false_child"]
        nxt[1::2] = nodes["true_child"]
        self._next = nxt
        self._roots = forest.roots.astype(np.intp)
        self._value = forest.value.astype(np.float32)
        self._base = np.float32(forest.base)
        self._depth = forest.depth
        self.x = np.zeros(forest.n_features, dtype=np.float32)

    def predict(self) -> float:
        go = self.x[self._feat] <= self._thr
        i = self._roots
        for _ in range(self._depth):
            i = self._next[(i << 1) | go[i]]
        # cumsum adds in order (sum() would add pairwise and round otherwise)
        v = np.cumsum(self._value[i])[-1] + self._base
        e = np.float32(1.0) / (np.float32(1.0) + np.exp(-abs(v)))
        return float(np.float32(1.0) - e if v < 0 else e)


# ---------------------------------------------------------------- selection


def probe_inputs(forest: Forest, n: int = 512, seed: int = 0) -> np.ndarray:
    """Rows that reach many leaves: each feature takes one of the trees' own
    thresholds, a neighbour of one, or a value spread over their range (a
    baseline's column that no tree splits on: residuals of a few hundred ppm)."""
    rng = np.random.default_rng(seed)
    inner = forest.nodes[forest.nodes["feature"] >= 0]
    x = np.zeros((n, forest.n_features), dtype=np.float32)
    read = set() if forest.baseline is None else set(forest.baseline.columns.tolist())
    for j in range(forest.n_features):
        thr = inner["threshold"][inner["feature"] == j]
        if thr.size == 0:
            if j in read:
                x[:, j] = rng.normal(0.0, 300.0, n).astype(np.float32)
            continue
        lo, hi = float(thr.min()), float(thr.max())
        span = max(hi - lo, 1e-3)
        pick = rng.choice(thr, n)
        spread = rng.uniform(lo - 0.2 * span, hi + 0.2 * span, n).astype(np.float32)
        kind = rng.integers(0, 4, n)
        col = np.where(kind == 0, pick, spread)
        col = np.where(kind == 1, np.nextafter(pick, np.float32(np.inf)), col)
        col = np.where(kind == 2, np.nextafter(pick, np.float32(-np.inf)), col)
        x[:, j] = col
    return x


def agreement(pred: Predictor, reference: OrtPredictor, rows: np.ndarray) -> float:
    """Largest absolute difference of ``pred`` from ONNX Runtime over ``rows``."""
    ref = reference.predict_batch(rows)
    worst = 0.0
    for row, r in zip(rows, ref, strict=True):
        pred.x[:] = row
        worst = max(worst, abs(pred.predict() - r))
    return worst


@dataclass
class Selection:
    predictor: Predictor
    reference: OrtPredictor
    notes: list[str]


def time_per_row_ns(pred: Predictor, rows: np.ndarray, n: int = 3000) -> float:
    """Median time of one ``predict()`` over ``n`` calls cycling through ``rows``
    (after one warm-up pass), in ns."""
    import time

    perf = time.perf_counter_ns
    for row in rows[: min(len(rows), 200)]:
        pred.x[:] = row
        pred.predict()
    ts = np.empty(n, dtype=np.int64)
    for k in range(n):
        pred.x[:] = rows[k % len(rows)]
        t0 = perf()
        pred.predict()
        ts[k] = perf() - t0
    return float(np.median(ts))


CHOICES = ("auto", "numba", "numpy", "onnxruntime")


def select_predictor(onnx_bytes: bytes, n_features: int, choice: str = "auto") -> Selection:
    """The predictor for ``choice`` (one of :data:`CHOICES`).

    ``auto`` times every candidate that reproduces ONNX Runtime within 1e-6 on
    probe rows (the numba walks, the numpy walk and ONNX Runtime itself) and
    keeps the fastest; ``numba`` and ``numpy`` keep the fastest walk of that
    kind, or fail when none can be trusted for this model; ``onnxruntime``
    uses ONNX Runtime without timing anything. The walks sum the same leaves
    in the same order, so each gives the same probability to the last bit.
    """
    if choice not in CHOICES:
        raise ModelError(f"runner.predictor={choice} is not one of {', '.join(CHOICES)}")
    reference = OrtPredictor(onnx_bytes, n_features, mode="run")
    notes: list[str] = []
    if choice == "onnxruntime":
        return Selection(reference, reference, ["ONNX Runtime, one thread, preallocated input"])
    kinds = {
        "auto": (NumbaCompleteForestPredictor, NumbaNodeForestPredictor, NumpyForestPredictor),
        "numba": (NumbaCompleteForestPredictor, NumbaNodeForestPredictor),
        "numpy": (NumpyForestPredictor,),
    }[choice]
    timed: list[tuple[float, Predictor, float]] = []
    try:
        forest = parse_forest(onnx_bytes)
        if forest.n_features != n_features:
            raise Unavailable(f"the trees read {forest.n_features} features, the model lists {n_features}")
    except Unavailable as why:
        if choice != "auto":
            raise ModelError(f"runner.predictor={choice} is not possible for this model: {why}; use auto or onnxruntime") from None
        notes.append(f"tree walks not used: {why}")
        probes = np.zeros((64, n_features), dtype=np.float32)
    else:
        probes = probe_inputs(forest)
        for cls in kinds:
            try:
                pred = cls(forest)
                worst = agreement(pred, reference, probes)
                if worst > MATCH_TOLERANCE:
                    raise Unavailable(f"differs from ONNX Runtime by {worst:.2e}")
            except Unavailable as why:
                notes.append(f"{cls.name} not used: {why}")
                continue
            timed.append((time_per_row_ns(pred, probes), pred, worst))
        if not timed and choice != "auto":
            raise ModelError(f"runner.predictor={choice} is not possible for this model: {'; '.join(notes)}; use auto or onnxruntime")
    if choice == "auto":
        timed.append((time_per_row_ns(reference, probes), reference, 0.0))
    ns, best, worst = min(timed, key=lambda c: c[0])
    others = ", ".join(f"{p.name} {t / 1e3:.1f} µs" for t, p, _ in timed if p is not best)
    what = (
        "ONNX Runtime, one thread, preallocated input" if best is reference
        else f"{best.name} tree walk ({len(forest.roots)} trees, depth {forest.depth}; matches ONNX Runtime within {worst:.1e})"
    )
    notes.append(f"{what}; median {ns / 1e3:.1f} µs a row" + (f", against {others}" if others else ""))
    return Selection(best, reference, notes)
