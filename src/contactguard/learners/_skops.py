"""sklearn models saved with skops (no pickle) and loaded with an allow-list."""

from __future__ import annotations

import io
import re
import zipfile
from pathlib import Path
from typing import Any

from contactguard.errors import ModelError

# skops refuses types it does not know to be safe unless they are named; these
# prefixes are the only ones a gradient-boosting model of ours contains.
_TRUSTED_PREFIXES = ("sklearn.", "numpy.")


def dump(model: Any, path: Path) -> None:
    import skops.io as sio

    path.write_bytes(canonical(sio.dumps(model)))


_ID = re.compile(r'("__id__": *)(\d+)|("file": *")(\d+)(\.npy")')


def canonical(data: bytes) -> bytes:
    """The same skops archive with Python object ids (which skops uses to name objects and
    their .npy files) renumbered in order of appearance and every zip entry dated 1980-01-01:
    the same model always writes the same bytes, so a retrain of unchanged data leaves its
    hash in dvc.lock as it was."""
    source = zipfile.ZipFile(io.BytesIO(data))
    numbers: dict[str, str] = {}

    def renumber(match: re.Match[str]) -> str:
        if match.group(2) is not None:
            return match.group(1) + numbers.setdefault(match.group(2), str(len(numbers) + 1))
        return match.group(3) + numbers.setdefault(match.group(4), str(len(numbers) + 1)) + match.group(5)

    schema = _ID.sub(renumber, source.read("schema.json").decode("utf-8"))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_STORED) as target:
        entries = []
        for info in source.infolist():
            name = info.filename
            if name == "schema.json":
                content = schema.encode("utf-8")
            else:
                stem, dot, ext = name.partition(".")
                if stem not in numbers:
                    raise ModelError(f"skops archive: {name} is not named in its schema")
                name, content = numbers[stem] + dot + ext, source.read(info)
            entries.append((name, content))
        for name, content in sorted(entries):
            target.writestr(zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0)), content)
    return out.getvalue()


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
