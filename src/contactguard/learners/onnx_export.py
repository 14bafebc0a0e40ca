"""ONNX export that looks the same for every library, and the parity check.

Every exported model has one float32 input "input" [N, F] and two outputs:
"label" int64 [N] and "probabilities" float32 [N, 2] (column 1 = collision),
no ZipMap. Converters name and shape these slightly differently (LightGBM's
label comes out as [1]); :func:`normalise` fixes that.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import numpy as np

from contactguard.artifact import PROBABILITIES, session
from contactguard.errors import ModelError

INPUT = "input"
LABEL = "label"
PARITY_ATOL = 1e-5


def floor_to_float32(threshold: float) -> float:
    """The largest float32 <= ``threshold``.

    Trees fitted in double compare ``x <= t`` with a double ``t``; ONNX
    stores ``t`` as float32, rounded to nearest. When ``t`` lies between two
    float32 values a < b and rounds up to b, an input equal to b goes left in
    ONNX and right natively (measured: a 0.88 probability difference on the
    offline data with LightGBM). For float32 inputs, ``x <= t`` holds exactly
    when ``x <= floor32(t)``, so this threshold gives the same tree.
    """
    f = np.float32(threshold)
    if np.isfinite(f) and float(f) > threshold:
        f = np.nextafter(f, np.float32(-np.inf))
    return float(f)


@contextlib.contextmanager
def _skl2onnx_tree_fix() -> Iterator[None]:
    # skl2onnx builds every tree node through tree_ensemble.add_node. Two
    # fixes for the call: (1) thresholds floored to float32 (see
    # floor_to_float32); (2) skl2onnx 1.20 passes a Python bool for a leaf's
    # nodes_missing_value_tracks_true with HistGradientBoosting, which
    # onnx.helper refuses ("Expected an int, got a boolean").
    import skl2onnx.common.tree_ensemble as te

    original = te.add_node

    def add_node(*args: Any, **kwargs: Any) -> Any:
        if "nodes_missing_value_tracks_true" in kwargs:
            kwargs["nodes_missing_value_tracks_true"] = int(kwargs["nodes_missing_value_tracks_true"])
        # positional: attr_pairs, is_classifier, tree_id, tree_weight, node_id, feature_id, mode, value, ...
        if len(args) > 7 and args[6] == "BRANCH_LEQ" and not kwargs.get("adjust_threshold_for_sklearn", False):
            args = (*args[:7], floor_to_float32(float(args[7])), *args[8:])
        return original(*args, **kwargs)

    te.add_node = add_node
    try:
        yield
    finally:
        te.add_node = original


def sklearn_to_onnx(model: Any, n_features: int) -> Any:
    from skl2onnx import convert_sklearn
    from skl2onnx.common.data_types import FloatTensorType

    with _skl2onnx_tree_fix():
        return convert_sklearn(
            model,
            initial_types=[(INPUT, FloatTensorType([None, n_features]))],
            options={id(model): {"zipmap": False}},
        )


def _rename_value(model: Any, old: str, new: str) -> None:
    if old == new:
        return
    for node in model.graph.node:
        node.output[:] = [new if o == old else o for o in node.output]
        node.input[:] = [new if i == old else i for i in node.input]
    for out in model.graph.output:
        if out.name == old:
            out.name = new


def _raise_default_opset(model: Any, version: int) -> None:
    """The model's default-domain opset at ``version`` at least (added where it
    has none: a graph of ai.onnx.ml nodes only, as onnxmltools writes)."""
    from onnx import helper

    defaults = [o for o in model.opset_import if o.domain in ("", "ai.onnx")]
    if not defaults:
        model.opset_import.append(helper.make_opsetid("", version))
    for o in defaults:
        o.version = max(o.version, version)


def _set_shape(value_info: Any, dims: list[int | str]) -> None:
    shape = value_info.type.tensor_type.shape
    del shape.dim[:]
    for d in dims:
        dim = shape.dim.add()
        if isinstance(d, int):
            dim.dim_value = d
        else:
            dim.dim_param = d


def normalise(model: Any, library: str) -> Any:
    """Rename and reshape the graph's input and outputs to the shared layout."""
    import onnx
    from onnx import TensorProto

    graph = model.graph
    if len(graph.input) != 1:
        raise ModelError(f"{library}: the ONNX converter made {len(graph.input)} inputs, expected 1")
    if graph.input[0].type.tensor_type.elem_type != TensorProto.FLOAT:
        raise ModelError(f"{library}: the ONNX input is not float32")
    n_features = graph.input[0].type.tensor_type.shape.dim[1].dim_value
    if graph.input[0].name != INPUT:
        old = graph.input[0].name
        for node in graph.node:
            node.input[:] = [INPUT if i == old else i for i in node.input]
        graph.input[0].name = INPUT
    _set_shape(graph.input[0], ["N", n_features])

    floats = [o for o in graph.output if o.type.tensor_type.elem_type == TensorProto.FLOAT]
    ints = [o for o in graph.output if o.type.tensor_type.elem_type == TensorProto.INT64]
    if len(floats) != 1 or len(ints) != 1 or len(graph.output) != 2:
        names = [o.name for o in graph.output]
        raise ModelError(f"{library}: unexpected ONNX outputs {names}; expected a label and a probability tensor (zipmap off)")
    _rename_value(model, floats[0].name, PROBABILITIES)
    _rename_value(model, ints[0].name, LABEL)
    for out in graph.output:
        _set_shape(out, ["N", 2] if out.name == PROBABILITIES else ["N"])
    # the order every consumer can rely on: label, probabilities
    outs = sorted(graph.output, key=lambda o: o.name != LABEL)
    new_outs = [onnx.ValueInfoProto() for _ in outs]
    for dst, src in zip(new_outs, outs, strict=True):
        dst.CopyFrom(src)
    del graph.output[:]
    graph.output.extend(new_outs)
    graph.name = library  # the converters name it by a fresh uuid: the same model would hash differently
    # onnxmltools lists the opsets in a set's order, which changes with the process's hash
    # seed: sorted, the same model hashes the same in every process
    opsets = sorted((o.domain, o.version) for o in model.opset_import)
    del model.opset_import[:]
    model.opset_import.extend(onnx.helper.make_opsetid(d, v) for d, v in opsets)
    del model.metadata_props[:]
    entry = model.metadata_props.add()
    entry.key, entry.value = "library", library
    onnx.checker.check_model(model)
    return model


def onnx_proba(model: Any, X: np.ndarray) -> np.ndarray:
    """Collision probability (n,) from an ONNX model."""
    sess = session(model)
    probs = sess.run([PROBABILITIES], {INPUT: np.ascontiguousarray(X, dtype=np.float32)})[0]
    return np.asarray(probs[:, 1], dtype=np.float64)


def check_parity(library: str, native_p: np.ndarray, onnx_p: np.ndarray, atol: float = PARITY_ATOL) -> float:
    """Largest |native - ONNX| probability; raise naming the library above ``atol``."""
    diff = np.abs(np.asarray(native_p, dtype=np.float64) - np.asarray(onnx_p, dtype=np.float64))
    worst = float(diff.max()) if diff.size else 0.0
    if not worst <= atol:
        row = int(np.argmax(diff))
        raise ModelError(
            f"{library}: ONNX probabilities differ from the native model's by {worst:.3g} "
            f"(row {row}; allowed {atol:g}); the export is not faithful, do not ship it"
        )
    return worst
