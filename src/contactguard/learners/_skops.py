"""sklearn models saved with skops (no pickle) and loaded with an allow-list."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from contactguard.errors import ModelError

# skops refuses types it does not know to be safe unless they are named; these
# prefixes are the only ones a gradient-boosting model of ours contains.
_TRUSTED_PREFIXES = ("sklearn.", "numpy.")


def dump(model: Any, path: Path) -> None:
    import skops.io as sio

    sio.dump(model, path)


def load(path: Path) -> Any:
    import skops.io as sio

    try:
        untrusted = sio.get_untrusted_types(file=path)
    except Exception as err:  # skops raises several types on a damaged file
        raise ModelError(f"{path}: not a readable skops file ({err.__class__.__name__}: {err}); retrain the model") from None
    foreign = [t for t in untrusted if not t.startswith(_TRUSTED_PREFIXES)]
    if foreign:
        raise ModelError(f"{path}: refuses to load types outside sklearn/numpy: {', '.join(foreign)}")
    return sio.load(path, trusted=untrusted)


def trusted_types(path: Path) -> list[str]:
    """The types in a skops file, for MLflow's ``skops_trusted_types``."""
    import skops.io as sio

    return list(sio.get_untrusted_types(file=path))
