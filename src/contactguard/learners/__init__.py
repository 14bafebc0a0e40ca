"""Learning libraries behind one interface.

Each learning library is one module here, named as the library is in
``params.yaml`` (``xgboost.py`` for ``xgboost``), holding one concrete
:class:`~contactguard.learners.base.Learner` subclass. The registry below lists
the modules without importing them (so reading the config does not load
XGBoost), and ``get_learner(library)`` imports the one asked for: a fifth library
is one new module plus its entry in ``conf/model``'s ``libraries``.
``build(library, knobs)`` gives an unfitted learner.
"""

from __future__ import annotations

import importlib
import inspect
import os
import pkgutil
from typing import Any

from contactguard.errors import ModelError

# OpenMP threads (sklearn hist, XGBoost, LightGBM) spin while they wait by
# default; on a machine whose cores are shared with other jobs that made small
# fits with 2 threads 5 to 10 times slower than with 1 (measured on 2 cores).
# Passive waiting costs little when the machine is idle. It only takes effect
# when set before the OpenMP runtime starts, so here, at import; a value the
# user set wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from contactguard.learners.base import Knobs, Learner  # noqa: E402

# modules of this package that hold no learner (private ones start with "_")
_NOT_LEARNERS = frozenset({"base", "baseline", "config", "onnx_export", "regressor"})


LIBRARIES = tuple(
    sorted(m.name for m in pkgutil.iter_modules(__path__) if not m.name.startswith("_") and m.name not in _NOT_LEARNERS)
)

__all__ = ["LIBRARIES", "Knobs", "Learner", "build", "get_learner"]


def get_learner(library: str) -> type[Learner]:
    if library not in LIBRARIES:
        raise ModelError(f"unknown library {library!r}; expected one of: {', '.join(LIBRARIES)}")
    module = importlib.import_module(f"{__name__}.{library}")
    found = [
        cls
        for _, cls in inspect.getmembers(module, inspect.isclass)
        if issubclass(cls, Learner) and not inspect.isabstract(cls) and cls.__module__ == module.__name__
    ]
    if len(found) != 1 or found[0].library != library:
        raise ModelError(f"{module.__file__}: expected one Learner subclass with library = {library!r}, found {[c.__name__ for c in found]}")
    return found[0]


def build(library: str, knobs: Knobs | dict[str, Any], seed: int = 0, n_threads: int = 1) -> Learner:
    """An unfitted learner of ``library`` with the paper's knobs."""
    k = knobs if isinstance(knobs, Knobs) else Knobs.from_dict(knobs)
    return get_learner(library)(k, seed=seed, n_threads=n_threads)
