"""Single-row predictors for the online path, all driven by the ONNX model.

Every predictor owns a float32 input buffer ``x`` (shape (F,)): write one
sample's features into it, call ``predict()``, get the collision probability
(float). Nothing is allocated or validated per call.

``OrtPredictor``
    ONNX Runtime, one thread, preallocated input (the reference).
``CompiledForestPredictor``
    the ONNX tree ensemble walked by a 20-line C function compiled with the
    system C compiler on first use (cached), called through ctypes.
``NumpyForestPredictor``
    the same walk vectorised over trees in numpy (kept for comparison).

:func:`select_predictor` keeps the fastest one that reproduces ONNX Runtime
within 1e-6 on probe inputs built from the trees' own thresholds (exact
threshold values included, so ``<`` against ``<=`` is exercised); figures are
in docs/online.md and benchmarks/bench_runner.py.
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

from contactguard.errors import ModelError

PROBABILITIES = "probabilities"
MATCH_TOLERANCE = 1e-6


class Predictor(Protocol):
    name: str
    x: np.ndarray

    def predict(self) -> float: ...


class Unavailable(Exception):
    """This predictor cannot serve this model here (the reason is the message)."""


# ---------------------------------------------------------------- ONNX Runtime


def ort_session(onnx_bytes: bytes):  # noqa: ANN201 (onnxruntime types)
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.log_severity_level = 3
    try:
        return ort.InferenceSession(onnx_bytes, so, providers=["CPUExecutionProvider"])
    except Exception as err:  # onnxruntime raises its own untyped errors on a bad model
        raise ModelError(f"ONNX model cannot be loaded by ONNX Runtime ({str(err).splitlines()[0][:200]}); re-export it") from None


class OrtPredictor:
    """ONNX Runtime on one preallocated (1, F) float32 input.

    ``mode``: ``run`` (session.run, input fed as a dict), ``ortvalue``
    (run_with_ort_values on an OrtValue sharing the buffer) or ``iobinding``
    (input and output bound once).
    """

    def __init__(self, onnx_bytes: bytes, n_features: int, mode: str = "run") -> None:
        import onnxruntime as ort

        self.session = ort_session(onnx_bytes)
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
    others = [n.op_type for n in g.node if n.op_type not in ("TreeEnsembleClassifier", "Identity")]
    if len(trees) != 1 or others:
        raise Unavailable(f"graph is not a single TreeEnsembleClassifier (nodes: {[n.op_type for n in g.node]})")
    node = trees[0]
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
"""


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


def select_predictor(onnx_bytes: bytes, n_features: int, choice: str = "auto") -> Selection:
    """The predictor for ``choice`` (``auto``, ``compiled``, ``onnxruntime``).

    ``auto`` prefers the compiled walk (measured fastest, docs/online.md) when
    it reproduces ONNX Runtime within 1e-6 on probe rows, else ONNX Runtime.
    """
    reference = OrtPredictor(onnx_bytes, n_features, mode="run")
    notes: list[str] = []
    if choice in ("auto", "compiled"):
        try:
            forest = parse_forest(onnx_bytes)
            if forest.n_features != n_features:
                raise Unavailable(f"the trees read {forest.n_features} features, the model lists {n_features}")
            compiled = CompiledForestPredictor(forest)
            worst = agreement(compiled, reference, probe_inputs(forest))
            if worst > MATCH_TOLERANCE:
                raise Unavailable(f"differs from ONNX Runtime by {worst:.2e}")
            notes.append(f"compiled tree walk ({len(forest.roots)} trees, depth {forest.depth}; matches ONNX Runtime within {worst:.1e})")
            return Selection(compiled, reference, notes)
        except Unavailable as why:
            if choice == "compiled":
                raise ModelError(f"runner.predictor=compiled is not possible for this model: {why}; use auto or onnxruntime") from None
            notes.append(f"compiled tree walk not used: {why}")
    notes.append("ONNX Runtime, one thread, preallocated input")
    return Selection(reference, reference, notes)
