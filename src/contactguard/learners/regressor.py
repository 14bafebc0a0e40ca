"""The regression variant of every library: contact location (mm) and force (N).

A :class:`Regressor` is built like a :class:`~contactguard.learners.base.Learner`
(the paper's knobs, a seed, threads) and uses that library's own knob mapping
(``Learner.native_params``) with the library's squared-error objective:
sklearn's ``GradientBoostingRegressor`` and ``HistGradientBoostingRegressor``,
XGBoost's ``reg:squarederror`` and LightGBM's ``regression``. It fits on
float32 features, predicts float64 values, and exports to ONNX with one float32
input "input" [N, F] and one float32 output named for its target [N, 1], split
thresholds floored to float32 as the classifiers' are (``onnx_export``), so the
export's values match the native model's within :data:`PARITY_ATOL`.

``transform="sqrt"`` fits the trees to the square root of a non-negative
target (a force: its errors grow with it) and gives back the square of their
clipped sum, ``max(sum, 0) ** 2``, natively and in the ONNX graph (the tree
ensemble, then ``Relu`` and ``Mul`` of that by itself, which the runner's walk
reproduces: ``online.predictor.parse_regressor``).

``baseline`` (a :class:`~contactguard.learners.baseline.ProfileBaseline`: the
location's, or the force's with a power of the residuals' magnitude): the
trees fit what a smooth function of the cable residuals' profile leaves of
the (transformed) target, and the output is their sum plus
it, natively and in the graph (the ensemble, then ``Add`` of the baseline's
float64 value cast to float32). With ``trees=False`` the output is the
baseline alone (the graph's ensemble is one leaf of 0, so the runner walks it
as any other).

:func:`merge_outputs` adds such graphs to the collision classifier's: one
``model.onnx``, one sha256, one registered version, so a localiser can never be
paired with a classifier of another run.

``clip=True`` (the location's): the output is clipped to the span of the
labels it was fitted on, natively and in the graph (a last ``Clip`` with the
span's float32 ends, which the runner reproduces). A cubic of the profile run
far outside the profiles it was fitted on gives places metres off the body
(out of fold on the offline contacts: from -121 to 62 mm); trees never leave
that span either.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from contactguard.errors import ModelError
from contactguard.learners.base import Knobs, as_features
from contactguard.learners.baseline import ProfileBaseline

INPUT = "input"
TRANSFORMS = ("none", "sqrt")
SQUARE_OPSET = 14  # Relu-14, Mul-14
CLIP_OPSET = 13  # Clip-13: its ends as inputs
# |native - ONNX| allowed, in the target's unit (mm, N): float32 sums of a few
# hundred leaves of values up to ~35 round at ~1e-5
PARITY_ATOL = 1e-3


class Regressor:
    """A gradient-boosting regressor of ``library`` on the paper's knobs."""

    def __init__(
        self, library: str, knobs: Knobs, seed: int = 0, n_threads: int = 1, transform: str = "none",
        baseline: ProfileBaseline | None = None, trees: bool = True, clip: bool = False,
    ) -> None:
        from contactguard.learners import build

        if transform not in TRANSFORMS:
            raise ModelError(f"{library} regressor: unknown target transform {transform!r}; one of {', '.join(TRANSFORMS)}")
        self.transform = transform
        # a fresh copy: every fit (each fold's) fits its own
        self.baseline = None if baseline is None else baseline.copy()
        if not trees and baseline is None:
            raise ModelError(f"{library} regressor: without trees it needs a baseline")
        self.trees = bool(trees)
        self.clip = bool(clip)
        # the labels' span (min, max) the output is clipped to, once fitted with clip
        self.span: tuple[float, float] | None = None
        self.library = library
        self.knobs = knobs
        self.seed = int(seed)
        self.n_threads = int(n_threads)
        self._learner = build(library, knobs, seed=seed, n_threads=n_threads)
        self._model: Any = None
        self.n_features: int | None = None

    def native_params(self, n_features: int) -> dict[str, Any]:
        if not self.trees:
            return {}
        p = dict(self._learner.native_params(n_features))
        if self.library == "xgboost":
            p["objective"] = "reg:squarederror"
            p.pop("eval_metric", None)
        elif self.library == "lightgbm":
            p["objective"] = "regression"
        return p

    def fit(self, X: Any, y: Any) -> Regressor:
        Xf = as_features(X)
        yf = np.asarray(y, dtype=np.float64).ravel()
        if len(Xf) != len(yf):
            raise ModelError(f"{self.library} regressor: {len(Xf)} feature rows but {len(yf)} targets")
        if len(yf) < 2 or not np.isfinite(yf).all():
            raise ModelError(f"{self.library} regressor: needs at least 2 rows of finite targets (got {len(yf)})")
        y_min, y_max = float(yf.min()), float(yf.max())
        if self.transform == "sqrt":
            if (yf < 0).any():
                raise ModelError(
                    f"{self.library} regressor: a square-root target needs labels >= 0, row {int(np.argmin(yf))} is "
                    f"{yf.min():g}; fix the label or set model.regression.force_transform: none"
                )
            yf = np.sqrt(yf)
        # float32 ends: what the graph's Clip holds, so native and export clip alike
        self.span = (float(np.float32(y_min)), float(np.float32(y_max))) if self.clip else None
        if self.baseline is not None:
            if max(self.baseline.columns) >= Xf.shape[1]:
                raise ModelError(f"{self.library} regressor: its baseline reads column {max(self.baseline.columns)} of {Xf.shape[1]} inputs")
            yf = yf - self.baseline.fit(Xf, yf).predict(Xf)
        self.n_features = Xf.shape[1]
        if not self.trees:
            return self
        params = self.native_params(Xf.shape[1])
        if self.library == "sklearn_gbm":
            from sklearn.ensemble import GradientBoostingRegressor

            self._model = GradientBoostingRegressor(**params).fit(Xf, yf)
        elif self.library == "sklearn_hist":
            from sklearn.ensemble import HistGradientBoostingRegressor
            from threadpoolctl import threadpool_limits

            with threadpool_limits(limits=self.n_threads, user_api="openmp"):
                self._model = HistGradientBoostingRegressor(**params).fit(Xf, yf)
        elif self.library == "xgboost":
            import xgboost as xgb

            dtrain = xgb.DMatrix(Xf, label=yf, nthread=self.n_threads)
            self._model = xgb.train(params, dtrain, num_boost_round=self.knobs.n_estimators)
        elif self.library == "lightgbm":
            import lightgbm as lgb

            self._model = lgb.train(params, lgb.Dataset(Xf, label=yf, params={"verbose": -1}), num_boost_round=self.knobs.n_estimators)
        else:
            raise ModelError(f"unknown library {self.library!r} for a regressor")
        return self

    def predict(self, X: Any) -> np.ndarray:
        Xf = as_features(X)
        if self.n_features is None:
            raise ModelError(f"{self.library} regressor: not fitted")
        if not self.trees:
            out = np.zeros(len(Xf))
        elif self.library == "xgboost":
            import xgboost as xgb

            out = self._model.predict(xgb.DMatrix(Xf, nthread=self.n_threads))
        elif self.library == "lightgbm":
            out = self._model.predict(Xf, num_threads=self.n_threads)
        elif self.library == "sklearn_hist":
            from threadpoolctl import threadpool_limits

            with threadpool_limits(limits=self.n_threads, user_api="openmp"):
                out = self._model.predict(Xf)
        else:
            out = self._model.predict(Xf)
        out = np.asarray(out, dtype=np.float64).ravel()
        if self.baseline is not None:
            out = out + self.baseline.predict(Xf)
        out = np.maximum(out, 0.0) ** 2 if self.transform == "sqrt" else out
        return out if self.span is None else np.clip(out, *self.span)

    def to_onnx(self, output: str) -> Any:
        """An ``onnx.ModelProto``: "input" float32 [N, F] -> ``output`` float32 [N, 1]."""
        if self.n_features is None:
            raise ModelError(f"{self.library} regressor: nothing to export; fit it first")
        n = self.n_features
        if not self.trees:
            model = _no_trees(n)
        elif self.library in ("sklearn_gbm", "sklearn_hist"):
            from skl2onnx import convert_sklearn
            from skl2onnx.common.data_types import FloatTensorType

            from contactguard.learners.onnx_export import _skl2onnx_tree_fix

            with _skl2onnx_tree_fix():
                model = convert_sklearn(self._model, initial_types=[(INPUT, FloatTensorType([None, n]))])
        elif self.library == "xgboost":
            import onnxmltools
            from onnxmltools.convert.common.data_types import FloatTensorType

            model = onnxmltools.convert_xgboost(self._model, initial_types=[(INPUT, FloatTensorType([None, n]))])
        else:
            import onnxmltools
            from onnxmltools.convert.common.data_types import FloatTensorType

            from contactguard.learners.lightgbm import Lightgbm

            floored = Lightgbm(self.knobs)
            floored._booster = self._model
            model = onnxmltools.convert_lightgbm(
                floored._float32_thresholds(), initial_types=[(INPUT, FloatTensorType([None, n]))]
            )
        model = _normalise(model, output, self.library)
        if self.baseline is not None:
            from contactguard.learners.onnx_export import _rename_value

            _rename_value(model, output, f"{output}_trees")
            self.baseline.add_to(model, f"{output}_trees", output)
            model.graph.output[0].name = output
        model = _square(model, output) if self.transform == "sqrt" else model
        return model if self.span is None else _clip(model, output, self.span)


def _no_trees(n_features: int) -> Any:
    """A ``TreeEnsembleRegressor`` of one leaf of 0 on "input" [N, F]: the
    ensemble a baseline-alone regressor adds its baseline to."""
    from onnx import TensorProto, helper

    node = helper.make_node(
        "TreeEnsembleRegressor", [INPUT], ["variable"], domain="ai.onnx.ml", n_targets=1,
        nodes_treeids=[0], nodes_nodeids=[0], nodes_featureids=[0], nodes_modes=["LEAF"], nodes_values=[0.0],
        nodes_truenodeids=[0], nodes_falsenodeids=[0], nodes_hitrates=[1.0], nodes_missing_value_tracks_true=[0],
        target_treeids=[0], target_nodeids=[0], target_ids=[0], target_weights=[0.0], post_transform="NONE", aggregate_function="SUM",
    )
    graph = helper.make_graph(
        [node], "baseline_alone", [helper.make_tensor_value_info(INPUT, TensorProto.FLOAT, [None, n_features])],
        [helper.make_tensor_value_info("variable", TensorProto.FLOAT, [None, 1])],
    )
    return helper.make_model(graph, opset_imports=[helper.make_opsetid("ai.onnx.ml", 1)])


def _normalise(model: Any, output: str, library: str) -> Any:
    from onnx import TensorProto

    from contactguard.learners.onnx_export import _rename_value, _set_shape

    g = model.graph
    if len(g.input) != 1 or g.input[0].type.tensor_type.elem_type != TensorProto.FLOAT:
        raise ModelError(f"{library} regressor: the ONNX export does not take one float32 input")
    if g.input[0].name != INPUT:
        old = g.input[0].name
        for node in g.node:
            node.input[:] = [INPUT if i == old else i for i in node.input]
        g.input[0].name = INPUT
    if len(g.output) != 1 or g.output[0].type.tensor_type.elem_type != TensorProto.FLOAT:
        raise ModelError(f"{library} regressor: unexpected ONNX outputs {[o.name for o in g.output]}; expected one float tensor")
    _rename_value(model, g.output[0].name, output)
    _set_shape(g.output[0], ["N", 1])
    return model


def _square(model: Any, output: str) -> Any:
    """``output`` := Relu(the trees' sum) * itself: the square of the clipped
    sum, in float32 as ONNX Runtime computes it."""
    from onnx import helper

    from contactguard.learners.onnx_export import _rename_value

    g = model.graph
    raw, clipped = f"{output}_sqrt", f"{output}_sqrt_clipped"
    _rename_value(model, output, raw)
    g.node.append(helper.make_node("Relu", [raw], [clipped], name=f"{output}_clip"))
    g.node.append(helper.make_node("Mul", [clipped, clipped], [output], name=f"{output}_square"))
    g.output[0].name = output
    if not any(o.domain in ("", "ai.onnx") for o in model.opset_import):
        # a graph of ai.onnx.ml nodes only (onnxmltools' XGBoost): the default
        # domain at a version whose Relu and Mul are today's (merge_outputs keeps
        # a classifier's higher one)
        model.opset_import.append(helper.make_opsetid("", SQUARE_OPSET))
    return model


def _clip(model: Any, output: str, span: tuple[float, float]) -> Any:
    """``output`` := Clip(it, the span's float32 ends): the graph's last node."""
    from onnx import helper, numpy_helper

    from contactguard.learners.onnx_export import _raise_default_opset, _rename_value

    g = model.graph
    raw = f"{output}_unclipped"
    _rename_value(model, output, raw)
    for end, value in zip(("lo", "hi"), span, strict=True):
        g.initializer.append(numpy_helper.from_array(np.asarray(value, np.float32), f"{output}_span_{end}"))
    g.node.append(helper.make_node("Clip", [raw, f"{output}_span_lo", f"{output}_span_hi"], [output], name=f"{output}_to_span"))
    g.output[0].name = output
    _raise_default_opset(model, CLIP_OPSET)
    return model


def onnx_values(model: Any, X: np.ndarray, output: str) -> np.ndarray:
    """The ``output`` column (n,) of an ONNX model for features ``X``."""
    from contactguard.artifact import session

    sess = session(model)
    out = sess.run([output], {sess.get_inputs()[0].name: np.ascontiguousarray(X, dtype=np.float32)})[0]
    return np.asarray(out, dtype=np.float64).reshape(len(X), -1)[:, 0]


def check_parity(library: str, target: str, native: np.ndarray, onnx: np.ndarray, atol: float = PARITY_ATOL) -> float:
    """Largest |native - ONNX| value; raise naming the library and target above ``atol``."""
    diff = np.abs(np.asarray(native, np.float64) - np.asarray(onnx, np.float64))
    worst = float(diff.max()) if diff.size else 0.0
    if not worst <= atol:
        raise ModelError(
            f"{library}: the ONNX {target} regressor differs from the native model by {worst:.3g} "
            f"(row {int(np.argmax(diff))}; allowed {atol:g}); the export is not faithful, do not ship it"
        )
    return worst


def merge_outputs(classifier: Any, regressors: dict[str, Any]) -> Any:
    """The classifier's ONNX graph with each regressor's graph added beside it:
    the same "input", one more output per regressor (its name). Names inside
    a regressor's graph get its output name as prefix.

    A regressor may read inputs after the classifier's (its first F columns
    are the classifier's: ``align.features.actuation_for: regressors``): the
    graph input is then as wide as the widest, and the classifier's tree
    ensemble, which reads its columns by index, gives the same probabilities."""
    import onnx

    merged = onnx.ModelProto()
    merged.CopyFrom(classifier)
    g = merged.graph
    graph_input = g.input[0].name  # "input" as the learners export it
    width = g.input[0].type.tensor_type.shape.dim[1]
    for reg in regressors.values():
        w = reg.graph.input[0].type.tensor_type.shape.dim[1].dim_value
        if w < width.dim_value:
            raise ModelError(f"a regressor reads {w} inputs but its classifier {width.dim_value}; the regressors' inputs start with the classifier's")
        width.dim_value = max(width.dim_value, w)
    # "ai.onnx" is the default domain's other name: one entry for both
    def domain(o: Any) -> str:
        return "" if o.domain == "ai.onnx" else o.domain

    opsets: dict[str, int] = {}
    for o in merged.opset_import:
        opsets[domain(o)] = max(opsets.get(domain(o), 0), o.version)
    for out_name, reg in regressors.items():
        rg = reg.graph

        def rename(name: str, prefix: str = out_name, source: str = rg.input[0].name) -> str:
            if name == source:
                return graph_input
            return name if name == prefix or not name else f"{prefix}__{name}"

        for init in rg.initializer:
            new = g.initializer.add()
            new.CopyFrom(init)
            new.name = rename(init.name)
        for node in rg.node:
            new = g.node.add()
            new.CopyFrom(node)
            new.name = rename(node.name) if node.name else f"{out_name}__node{len(g.node)}"
            new.input[:] = [rename(i) for i in node.input]
            new.output[:] = [rename(o) for o in node.output]
        out = g.output.add()
        out.CopyFrom(rg.output[0])
        for o in reg.opset_import:
            opsets[domain(o)] = max(opsets.get(domain(o), 0), o.version)
    del merged.opset_import[:]
    for domain, version in sorted(opsets.items()):  # one order in every process (the model's sha256)
        merged.opset_import.append(onnx.helper.make_opsetid(domain, version))
    onnx.checker.check_model(merged)
    return merged
