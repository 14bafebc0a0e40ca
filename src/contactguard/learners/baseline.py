"""The smooth baselines the location and force regressors' trees correct.

Trees give back the values they were shown: between the places the offline
contacts touched they hold the nearest one, and that is where most of the
location error lies (docs/evaluation.md). A contact's place is written in the
shape of the bending it adds along the body, the cable residuals of the three
nodes (``dataset.actuation.cable_residuals``): :func:`along_profile` takes each
node's residual vector along their common direction (their sum's), divided by
the norm of the three (+ 1 ppm, as the residual profile is), so a contact on
either side of the bend reads alike. :class:`ProfileBaseline` fits a
polynomial of that profile to the location (``StandardScaler``,
``PolynomialFeatures``, ``Ridge``: sklearn's), which runs on smoothly between
the places; the trees then fit what it leaves (``learners.regressor``).

Giving the trees the profile as an input instead does not help: they split on
it and hold the places again (docs/training.md). ``weight="sqrt_magnitude"``
weighs each contact row in the ridge fit by the square root of the profile's
magnitude: a graze's profile, a few tens of ppm, is mostly what the cable map
leaves and noise, and should pull the polynomial less than a press's.

The force's baseline is the same polynomial times a power of the profile's
magnitude (``power``: the norm of the three along-profile residuals + 1 ppm,
raised to 0.5 for a square-root target, 1 for the force itself), fitted
without an intercept: a point force bends the nodes in proportion to it, so
the baseline carries on in proportion beyond the largest force the offline
contacts pressed, where trees hold the largest value they were shown.

The same function goes into the ONNX graph (:meth:`ProfileBaseline.add_to`),
in float64 and cast to float32 once, which the runner reproduces
(``online.predictor.parse_regressor``); only elementwise arithmetic (``Pow``
with a constant exponent for the force's), ``Gather``, ``Pad`` and ``MatMul``,
whose meaning no opset since 13 changes (a graph
below 13, as onnxmltools writes LightGBM's, is raised to it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from contactguard.errors import ModelError

#: the nodes the baseline reads, in :func:`along_profile` order
NODES = 3
MAX_DEGREE = 3
#: the default domain's opset the graph needs at least (Pad with its pads as an input)
MIN_OPSET = 13
#: the op types :meth:`ProfileBaseline.add_to` writes, in order (the runner checks them)
OPS = (
    "Gather", "Cast", "Gather", "Gather", "MatMul", "MatMul", "Mul", "Mul", "Add", "Sqrt", "Add", "Div", "Div", "Mul", "Mul", "Add",
    "Mul", "MatMul", "Sqrt", "Add", "Div", "Sub", "Div", "Pad", "Gather", "Gather", "Gather", "Mul", "Mul", "MatMul", "Cast",
)
#: the op types with a magnitude ``power``: each term times Pow(the profile's norm + 1, power)
OPS_WEIGHTED = OPS[:-2] + ("Pow", "Mul") + OPS[-2:]
#: the powers of the magnitude a baseline may carry (0: none, the location's)
POWERS = (0.0, 0.5, 1.0)
#: how the ridge fit weighs the rows (its value only, not the graph, depends on it)
WEIGHTS = ("none", "sqrt_magnitude")


def residual_columns(columns: Sequence[str]) -> list[int] | None:
    """The indices of the residual bending columns ``n<k>_cable_res_{x,y}_ppm``
    (x, y per node) in ``columns``; None when the inputs have no cable residuals."""
    names = [f"n{k}_cable_res_{axis}_ppm" for k in range(NODES) for axis in ("x", "y")]
    if not all(n in columns for n in names):
        return None
    return [list(columns).index(n) for n in names]


def along_profile(residuals: np.ndarray) -> np.ndarray:
    """(n, 3): each node's residual (n, 6: x, y per node, ppm) along the
    direction of their sum, over the norm of the three + 1 ppm; the ONNX graph's arithmetic."""
    return profile_and_magnitude(residuals)[0]


def profile_and_magnitude(residuals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`along_profile` and the norm + 1 ppm it divides by ((n, 1), ppm)."""
    r = np.asarray(residuals, dtype=np.float64)
    rx, ry = r[:, 0::2], r[:, 1::2]
    tx, ty = rx @ np.ones((NODES, 1)), ry @ np.ones((NODES, 1))
    tn = np.sqrt(tx * tx + ty * ty) + 1.0
    p = rx * (tx / tn) + ry * (ty / tn)
    sn = np.sqrt((p * p) @ np.ones((NODES, 1))) + 1.0
    return p / sn, sn


class ProfileBaseline:
    """The location as a polynomial of degree ``degree`` of :func:`along_profile`,
    ridge-fitted (``alpha``, on the standardised profile) on the residual
    columns ``columns`` of the regressor's input; with ``power`` > 0 (a
    force), each term times the profile's magnitude to that power, no intercept;
    ``weight``: the rows' weights in the fit (:data:`WEIGHTS`)."""

    def __init__(self, columns: Sequence[int], degree: int = 3, alpha: float = 1.0, power: float = 0.0, weight: str = "none") -> None:
        if len(columns) != 2 * NODES:
            raise ModelError(f"a profile baseline reads {2 * NODES} residual columns (x, y per node), got {len(columns)}")
        if not 1 <= degree <= MAX_DEGREE:
            raise ModelError(f"a profile baseline's degree is 1 to {MAX_DEGREE} (the ONNX graph's products of three), got {degree}")
        if float(power) not in POWERS:
            raise ModelError(f"a profile baseline's magnitude power is one of {', '.join(f'{p:g}' for p in POWERS)}, got {power}")
        if weight not in WEIGHTS:
            raise ModelError(f"a profile baseline's row weight is one of {', '.join(WEIGHTS)}, got {weight!r}")
        self.columns = [int(c) for c in columns]
        self.degree = int(degree)
        self.alpha = float(alpha)
        self.power = float(power)
        self.weight = weight
        self._pipe: Any = None

    def copy(self) -> ProfileBaseline:
        """An unfitted baseline of the same kind."""
        return ProfileBaseline(self.columns, self.degree, self.alpha, self.power, self.weight)

    def _design(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return profile_and_magnitude(np.asarray(X)[:, self.columns])

    def fit(self, X: np.ndarray, y: np.ndarray) -> ProfileBaseline:
        from sklearn.linear_model import Ridge
        from sklearn.pipeline import make_pipeline
        from sklearn.preprocessing import PolynomialFeatures, StandardScaler

        profile, magnitude = self._design(X)
        w = np.sqrt(magnitude[:, 0]) if self.weight == "sqrt_magnitude" else None
        # each term times the magnitude's power (0: times 1, with an intercept; a force's: none, it grows from 0)
        self._pipe = make_pipeline(StandardScaler(), PolynomialFeatures(self.degree), Ridge(alpha=self.alpha, fit_intercept=self.power == 0.0))
        scaler, poly, ridge = (step for _, step in self._pipe.steps)
        ridge.fit(poly.fit_transform(scaler.fit_transform(profile)) * magnitude**self.power, np.asarray(y, dtype=np.float64), sample_weight=w)
        return self

    def predict(self, X: np.ndarray) -> np.ndarray:
        if self._pipe is None:
            raise ModelError("profile baseline: not fitted")
        profile, magnitude = self._design(X)
        scaler, poly, ridge = (step for _, step in self._pipe.steps)
        return np.asarray(ridge.predict(poly.transform(scaler.transform(profile)) * magnitude**self.power), dtype=np.float64)

    def terms(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(mean, scale, factors, coef)``: z = (profile - mean) / scale; each
        term is the product of ``factors`` (T, 3) entries of [z, 1] (index
        3 is the 1), weighted by ``coef`` (T,), the intercept in the constant term's."""
        if self._pipe is None:
            raise ModelError("profile baseline: not fitted")
        scaler, poly, ridge = (step for _, step in self._pipe.steps)
        factors = np.full((len(poly.powers_), MAX_DEGREE), NODES, dtype=np.int64)
        for t, powers in enumerate(poly.powers_):
            idx = [j for j, p in enumerate(powers) for _ in range(int(p))]
            factors[t, : len(idx)] = idx
        coef = np.asarray(ridge.coef_, dtype=np.float64).copy()
        coef[int(np.flatnonzero(poly.powers_.sum(axis=1) == 0)[0])] += float(ridge.intercept_)
        return np.asarray(scaler.mean_, np.float64), np.asarray(scaler.scale_, np.float64), factors, coef

    def to_dict(self) -> dict[str, Any]:
        """What metadata.json records (the columns by index of the regressor's input)."""
        return {
            "kind": "residual_profile_polynomial", "degree": self.degree, "alpha": self.alpha, "power": self.power,
            "weight": self.weight, "columns": self.columns,
        }

    def add_to(self, model: Any, trees: str, output: str) -> None:
        """``output`` := ``trees`` (the ensemble's float32 sum, [N, 1]) + the
        baseline of the graph input, computed in float64 and cast once."""
        from onnx import TensorProto, helper, numpy_helper

        from contactguard.learners.onnx_export import _raise_default_opset

        g = model.graph
        mean, scale, factors, coef = self.terms()
        p = f"{output}_baseline"
        consts = {
            "cols": np.asarray(self.columns, np.int64), "xi": np.arange(0, 2 * NODES, 2, dtype=np.int64),
            "yi": np.arange(1, 2 * NODES, 2, dtype=np.int64), "ones": np.ones((NODES, 1)), "one": np.ones(1),
            "mean": mean, "scale": scale, "pads": np.asarray([0, 0, 0, 1], np.int64), "padv": np.asarray(1.0),
            "f0": factors[:, 0].copy(), "f1": factors[:, 1].copy(), "f2": factors[:, 2].copy(), "coef": coef.reshape(-1, 1),
        }
        if self.power:
            consts["power"] = np.asarray(self.power)
        for name, value in consts.items():
            g.initializer.append(numpy_helper.from_array(value, f"{p}_{name}"))
        input_name = g.input[0].name

        def node(op: str, inputs: list[str], out: str, **attrs: Any) -> str:
            name = f"{p}_{out}"
            g.node.append(helper.make_node(op, [i if i in (input_name, trees) else f"{p}_{i}" for i in inputs], [name], name=name, **attrs))
            return out

        node("Gather", [input_name, "cols"], "r32", axis=1)
        node("Cast", ["r32"], "r", to=TensorProto.DOUBLE)
        node("Gather", ["r", "xi"], "rx", axis=1)
        node("Gather", ["r", "yi"], "ry", axis=1)
        node("MatMul", ["rx", "ones"], "tx")
        node("MatMul", ["ry", "ones"], "ty")
        node("Mul", ["tx", "tx"], "tx2")
        node("Mul", ["ty", "ty"], "ty2")
        node("Add", ["tx2", "ty2"], "t2")
        node("Sqrt", ["t2"], "tr")
        node("Add", ["tr", "one"], "tn")
        node("Div", ["tx", "tn"], "ux")
        node("Div", ["ty", "tn"], "uy")
        node("Mul", ["rx", "ux"], "px")
        node("Mul", ["ry", "uy"], "py")
        node("Add", ["px", "py"], "p")
        node("Mul", ["p", "p"], "p2")
        node("MatMul", ["p2", "ones"], "s2")
        node("Sqrt", ["s2"], "sr")
        node("Add", ["sr", "one"], "sn")
        node("Div", ["p", "sn"], "prof")
        node("Sub", ["prof", "mean"], "zc")
        node("Div", ["zc", "scale"], "z")
        node("Pad", ["z", "pads", "padv"], "z1", mode="constant")
        node("Gather", ["z1", "f0"], "g0", axis=1)
        node("Gather", ["z1", "f1"], "g1", axis=1)
        node("Gather", ["z1", "f2"], "g2", axis=1)
        node("Mul", ["g0", "g1"], "g01")
        node("Mul", ["g01", "g2"], "terms")
        if self.power:
            node("Pow", ["sn", "power"], "w")
            node("Mul", ["terms", "w"], "wterms")
        node("MatMul", ["wterms" if self.power else "terms", "coef"], "value")
        node("Cast", ["value"], "value32", to=TensorProto.FLOAT)
        g.node.append(helper.make_node("Add", [trees, f"{p}_value32"], [output], name=f"{output}_plus_baseline"))
        # onnxmltools writes LightGBM's at 8 or 9; the merged model keeps the highest
        _raise_default_opset(model, MIN_OPSET)
