"""Single-row predictors for the online path, all driven by the ONNX model.

Every predictor owns a float32 input buffer ``x`` (shape (F,)): write one
sample's features into it, call ``predict()``, get the collision probability
(float). Nothing is allocated or validated per call.

``OrtPredictor``
    ONNX Runtime, one thread, preallocated input (the reference).
``CompiledForestPredictor``
    the ONNX tree ensemble walked node by node by a small C function compiled
    with the system C compiler on first use (cached), called through ctypes.
``CompleteForestPredictor``
    the same trees padded to complete binary trees of one depth and stored
    level by level (8 bytes a split), walked without a data-dependent branch:
    ``i = 2i + 2 - (x[f] <= t)``. Smaller in cache and free of branch
    mispredictions, so usually the fastest for shallow trees (docs/online.md).
``NumpyForestPredictor``
    the same walk vectorised over trees in numpy (kept for comparison).

:func:`select_predictor` times the compiled walks that reproduce ONNX Runtime
within 1e-6 on probe inputs built from the trees' own thresholds (exact
threshold values included, so ``<`` against ``<=`` is exercised) and keeps
the fastest; figures are in docs/online.md and benchmarks/bench_runner.py.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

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
    shape = g.input[0].type.tensor_type.shape.dim
    n_features = shape[1].dim_value if len(shape) == 2 and shape[1].dim_value else int(feat.max()) + 1
    return Forest(nodes, value, roots, _depth(nodes, roots), float(base_values[0]), True, n_features)


def _source_of(g, name: str) -> str | None:  # noqa: ANN001 (onnx GraphProto)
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
            return name if n.op_type == "TreeEnsembleClassifier" else None
    return None


def _depth(nodes: np.ndarray, roots: np.ndarray) -> int:
    depth, frontier = 0, roots.astype(np.int64)
    while True:
        inner = frontier[nodes["feature"][frontier] >= 0]
        if inner.size == 0:
            return depth
        frontier = np.concatenate([nodes["true_child"][inner], nodes["false_child"][inner]])
        depth += 1


# ---------------------------------------------------------------- compiled walk

_C_SOURCE = r"""
#include <math.h>
#include <stdint.h>

typedef struct { int32_t feature; float threshold; int32_t true_child; int32_t false_child; } cg_node;
typedef struct {
  const cg_node* nodes; const double* value; const int32_t* roots;
  int32_t n_trees; int32_t logistic; double base;
} cg_forest;

/* Collision probability of one row x (float32, the model's features). */
double cg_predict(const cg_forest* m, const float* x) {
  double s = m->base;
  const cg_node* nodes = m->nodes;
  for (int32_t t = 0; t < m->n_trees; ++t) {
    int32_t i = m->roots[t];
    int32_t f;
    while ((f = nodes[i].feature) >= 0)
      i = (x[f] <= nodes[i].threshold) ? nodes[i].true_child : nodes[i].false_child;
    s += m->value[i];
  }
  return m->logistic ? 1.0 / (1.0 + exp(-s)) : s;
}

/* The same sum over complete trees of depth `depth`, splits in level order
   (children of i at 2i+1 when x <= threshold, else 2i+2), 2^depth leaves each. */
typedef struct { int32_t feature; float threshold; } cg_split;
typedef struct {
  const cg_split* splits; const double* leaves;
  int32_t n_trees; int32_t depth; int32_t logistic; double base;
} cg_complete;

double cg_predict_complete(const cg_complete* m, const float* x) {
  const int32_t d = m->depth, n_inner = (1 << d) - 1;
  const cg_split* sp = m->splits;
  const double* v = m->leaves;
  double s = m->base;
  for (int32_t t = 0; t < m->n_trees; ++t, sp += n_inner, v += n_inner + 1) {
    int32_t i = 0;
    for (int32_t k = 0; k < d; ++k)
      i = 2 * i + 2 - (x[sp[i].feature] <= sp[i].threshold);
    s += v[i - n_inner];
  }
  return m->logistic ? 1.0 / (1.0 + exp(-s)) : s;
}
"""


class _CComplete(ctypes.Structure):
    _fields_ = [
        ("splits", ctypes.c_void_p),
        ("leaves", ctypes.c_void_p),
        ("n_trees", ctypes.c_int32),
        ("depth", ctypes.c_int32),
        ("logistic", ctypes.c_int32),
        ("base", ctypes.c_double),
    ]


class _CForest(ctypes.Structure):
    _fields_ = [
        ("nodes", ctypes.c_void_p),
        ("value", ctypes.c_void_p),
        ("roots", ctypes.c_void_p),
        ("n_trees", ctypes.c_int32),
        ("logistic", ctypes.c_int32),
        ("base", ctypes.c_double),
    ]


def cache_dir() -> Path:
    """Where the compiled walker is kept: ``CONTACTGUARD_CACHE_DIR``, else the user cache."""
    if os.environ.get("CONTACTGUARD_CACHE_DIR"):
        return Path(os.environ["CONTACTGUARD_CACHE_DIR"])
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "contactguard"


_LIB: ctypes.CDLL | None = None


def _compiled_library() -> ctypes.CDLL:
    """The walker library, compiled once per machine and source (atomically, so
    concurrent processes may race safely)."""
    global _LIB
    if _LIB is not None:
        return _LIB
    digest = hashlib.sha256((_C_SOURCE + sys.platform).encode()).hexdigest()[:16]
    target = cache_dir() / f"forest-{digest}.so"
    if not target.exists():
        cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")
        if not cc:
            raise Unavailable("no C compiler (cc, gcc or clang) on PATH")
        target.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
            src, out = Path(tmp) / "forest.c", Path(tmp) / "forest.so"
            src.write_text(_C_SOURCE)
            try:
                subprocess.run(
                    [cc, "-O2", "-shared", "-fPIC", "-o", str(out), str(src), "-lm"],
                    check=True, capture_output=True, timeout=120,
                )
            except (OSError, subprocess.SubprocessError) as err:
                raise Unavailable(f"the C compiler failed ({err.__class__.__name__})") from None
            os.replace(out, target)
    try:
        lib = ctypes.CDLL(str(target))
    except OSError as err:
        raise Unavailable(f"compiled walker cannot be loaded ({err})") from None
    lib.cg_predict.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    lib.cg_predict.restype = ctypes.c_double
    lib.cg_predict_complete.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    lib.cg_predict_complete.restype = ctypes.c_double
    _LIB = lib
    return lib


class CompiledForestPredictor:
    name = "compiled"

    def __init__(self, forest: Forest) -> None:
        lib = _compiled_library()
        self.forest = forest
        # The arrays must outlive the struct that points into them: kept on self.
        self._nodes = np.ascontiguousarray(forest.nodes)
        self._value = np.ascontiguousarray(forest.value, dtype=np.float64)
        self._roots = np.ascontiguousarray(forest.roots, dtype=np.int32)
        self._struct = _CForest(
            self._nodes.ctypes.data, self._value.ctypes.data, self._roots.ctypes.data,
            len(self._roots), int(forest.logistic), forest.base,
        )
        self.x = np.zeros(forest.n_features, dtype=np.float32)
        self._fn = lib.cg_predict
        self._args = (ctypes.addressof(self._struct), self.x.ctypes.data)

    def predict(self) -> float:
        return self._fn(*self._args)  # type: ignore[no-any-return]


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


class CompleteForestPredictor:
    name = "compiled-complete"

    def __init__(self, forest: Forest) -> None:
        lib = _compiled_library()
        self.forest = forest
        splits, leaves = complete_layout(forest)
        # kept on self: the struct points into them
        self._splits = np.ascontiguousarray(splits.reshape(-1) if splits.size else np.zeros(1, SPLIT_DTYPE))
        self._leaves = np.ascontiguousarray(leaves.reshape(-1))
        self._struct = _CComplete(
            self._splits.ctypes.data, self._leaves.ctypes.data,
            len(forest.roots), forest.depth, int(forest.logistic), forest.base,
        )
        self.x = np.zeros(forest.n_features, dtype=np.float32)
        self._fn = lib.cg_predict_complete
        self._args = (ctypes.addressof(self._struct), self.x.ctypes.data)

    def predict(self) -> float:
        return self._fn(*self._args)  # type: ignore[no-any-return]


class NumpyForestPredictor:
    """All trees walked in lockstep, one level per step (depth steps)."""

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
        self._value = forest.value
        self._depth = forest.depth
        self.x = np.zeros(forest.n_features, dtype=np.float32)

    def predict(self) -> float:
        go = self.x[self._feat] <= self._thr
        i = self._roots
        for _ in range(self._depth):
            i = self._next[(i << 1) | go[i]]
        s = float(self._value[i].sum()) + self.forest.base
        return 1.0 / (1.0 + math.exp(-s))


# ---------------------------------------------------------------- selection


def probe_inputs(forest: Forest, n: int = 512, seed: int = 0) -> np.ndarray:
    """Rows that reach many leaves: each feature takes one of the trees' own
    thresholds, a neighbour of one, or a value spread over their range."""
    rng = np.random.default_rng(seed)
    inner = forest.nodes[forest.nodes["feature"] >= 0]
    x = np.zeros((n, forest.n_features), dtype=np.float32)
    for j in range(forest.n_features):
        thr = inner["threshold"][inner["feature"] == j]
        if thr.size == 0:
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


def select_predictor(onnx_bytes: bytes, n_features: int, choice: str = "auto") -> Selection:
    """The predictor for ``choice`` (``auto``, ``compiled``, ``onnxruntime``).

    ``auto`` and ``compiled`` time the compiled walks (node by node, and
    complete trees level by level) that reproduce ONNX Runtime within 1e-6 on
    probe rows and keep the fastest; ``auto`` falls back to ONNX Runtime when
    neither can be used. The walks sum the same leaves in the same order, so
    either gives the same probability to the last bit.
    """
    reference = OrtPredictor(onnx_bytes, n_features, mode="run")
    notes: list[str] = []
    if choice in ("auto", "compiled"):
        try:
            forest = parse_forest(onnx_bytes)
            if forest.n_features != n_features:
                raise Unavailable(f"the trees read {forest.n_features} features, the model lists {n_features}")
            probes = probe_inputs(forest)
            timed: list[tuple[float, Predictor, float]] = []
            for cls in (CompleteForestPredictor, CompiledForestPredictor):
                try:
                    pred = cls(forest)
                    worst = agreement(pred, reference, probes)
                    if worst > MATCH_TOLERANCE:
                        raise Unavailable(f"differs from ONNX Runtime by {worst:.2e}")
                except Unavailable as why:
                    notes.append(f"{cls.name} not used: {why}")
                    continue
                timed.append((time_per_row_ns(pred, probes), pred, worst))
            if not timed:
                raise Unavailable("no compiled walk reproduces this model")
            ns, best, worst = min(timed, key=lambda c: c[0])
            others = ", ".join(f"{p.name} {t / 1e3:.1f} µs" for t, p, _ in timed if p is not best)
            notes.append(
                f"{best.name} tree walk ({len(forest.roots)} trees, depth {forest.depth}; "
                f"matches ONNX Runtime within {worst:.1e}; median {ns / 1e3:.1f} µs a row"
                + (f", against {others})" if others else ")")
            )
            return Selection(best, reference, notes)
        except Unavailable as why:
            if choice == "compiled":
                raise ModelError(f"runner.predictor=compiled is not possible for this model: {why}; use auto or onnxruntime") from None
            notes.append(f"compiled tree walk not used: {why}")
    notes.append("ONNX Runtime, one thread, preallocated input")
    return Selection(reference, reference, notes)
