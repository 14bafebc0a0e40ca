"""Typed, validated configuration.

``conf/`` (Hydra) is the source of truth; ``params.yaml`` is its committed
composition, which every stage reads through :func:`load_params`. A wrong value
is refused with one line that names the key.

Each concern owns its section's model in its own package (``rig.config``,
``vision.config``...); this module only puts them together.
"""

from __future__ import annotations

import os
from pathlib import Path
from collections.abc import Mapping
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, Field, ValidationError

from contactguard import paths
from contactguard.dataset.config import AlignConfig
from contactguard.errors import ConfigError
from contactguard.evaluation.config import EvaluateConfig
from contactguard.learners.config import ModelConfig
from contactguard.online.config import RunnerConfig
from contactguard.recordings.config import SourceConfig
from contactguard.rig.config import SimConfig
from contactguard.section import Section
from contactguard.tracking.config import MlflowConfig
from contactguard.tuning.config import CVConfig, TuneConfig
from contactguard.vision.config import VisionConfig


class Params(Section):
    seed: int = Field(ge=0)
    mlflow: MlflowConfig
    source: SourceConfig
    sim: SimConfig
    vision: VisionConfig
    align: AlignConfig
    cv: CVConfig
    model: ModelConfig
    tune: TuneConfig
    evaluate: EvaluateConfig
    runner: RunnerConfig


FIX_IN_CONF = "fix it in conf/ and run 'contactguard config compose'"
FIX_IN_EXPERIMENT = (
    "fix the override (dvc exp run -S {key}=...) and run it again; params.yaml keeps the refused value "
    "until 'git restore params.yaml' (or 'contactguard config compose')"
)
"""The hint when ``dvc exp run`` (DVC_EXP_NAME set) composed params.yaml with -S overrides."""
SectionT = TypeVar("SectionT", bound=BaseModel)


def format_error(err: ValidationError, source: str, fix: str = FIX_IN_CONF) -> str:
    """One line for a validation error: ``source``, the dotted key, what is wrong and ``fix``."""
    first = err.errors()[0]
    key = ".".join(str(p) for p in first["loc"]) or "(top level)"
    kind = first["type"]
    if kind == "missing":
        what = "is missing"
    elif kind == "extra_forbidden":
        what = "is not a known key"
    else:
        got = first.get("input")
        # a check that spans a section gets the whole section as input: leave it out
        shown = "" if isinstance(got, (dict, list)) else f" (got {got!r})"
        what = f"{first['msg']}{shown}"
    more = f" (and {len(err.errors()) - 1} more)" if len(err.errors()) > 1 else ""
    return f"{source}: {key} {what}{more}; {fix.replace('{key}', key)}"


def params_from_dict(data: dict[str, Any], source: str = "params", fix: str | None = None) -> Params:
    """Validate a plain dict (parsed params.yaml or a composed config); ``fix`` is the
    hint (default: edit conf/, or the -S override under ``dvc exp run``)."""
    if fix is None:
        fix = FIX_IN_EXPERIMENT if os.environ.get("DVC_EXP_NAME") else FIX_IN_CONF
    try:
        return Params.model_validate(data)
    except ValidationError as err:
        raise ConfigError(format_error(err, source, fix)) from None


def with_overrides(
    cfg: SectionT, changes: Mapping[str, Any], source: str = "command line", fix: str = "fix the option"
) -> SectionT:
    """``cfg`` with ``changes`` (dotted keys into the section, e.g. ``stream.port``;
    a value of None keeps what is there), validated; a bad value is one line
    naming ``source`` and the key."""
    data = cfg.model_dump()
    for dotted, value in changes.items():
        if value is None:
            continue
        node = data
        *parents, leaf = dotted.split(".")
        for k in parents:
            node = node[k]
        node[leaf] = value
    try:
        return type(cfg).model_validate(data)
    except ValidationError as err:
        raise ConfigError(format_error(err, source, fix)) from None


def load_params(path: str | os.PathLike[str] = paths.PARAMS) -> Params:
    """Read and validate ``params.yaml``."""
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"{p}: not found; run 'contactguard config compose' in the project root")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as err:
        raise ConfigError(f"{p}: not valid YAML ({err.__class__.__name__}); regenerate it with 'contactguard config compose'") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: expected a mapping at the top level")
    return params_from_dict(data, str(p))


def compose(overrides: list[str] | None = None, conf_dir: str | os.PathLike[str] = paths.CONF_DIR) -> dict[str, Any]:
    """Compose ``conf/`` with Hydra (no Hydra runtime, as DVC does) into a plain dict."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.errors import HydraException
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    try:
        with initialize_config_dir(config_dir=str(Path(conf_dir).resolve()), version_base=None):
            cfg = hydra_compose(config_name="config", overrides=list(overrides or []))
        data = OmegaConf.to_container(cfg, resolve=True)
    except (HydraException, OmegaConfBaseException) as err:
        first = str(err).splitlines()[0]
        raise ConfigError(f"{conf_dir}: cannot compose: {first}{_did_you_mean(first, conf_dir)}") from None
    assert isinstance(data, dict)
    return data  # type: ignore[return-value]


def leaf_keys(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """Dotted key -> value for every leaf of a nested mapping."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        if isinstance(v, Mapping) and v:
            out |= leaf_keys(v, f"{prefix}{k}.")
        else:
            out[f"{prefix}{k}"] = v
    return out


def _did_you_mean(message: str, conf_dir: str | os.PathLike[str]) -> str:
    """' (did you mean sim.placements?)' for Hydra's "Could not override 'sim.placments'"."""
    import difflib
    import re

    found = re.search(r"override '([^']+)'", message)
    if not found:
        return ""
    try:
        keys = list(leaf_keys(compose(None, conf_dir)))
    except ConfigError:
        return ""
    keys += sorted({k.rsplit(".", 1)[0] for k in keys if "." in k})  # a section is a key too
    close = difflib.get_close_matches(found.group(1).lstrip("+~"), keys, n=1, cutoff=0.75)
    return f" (did you mean {close[0]}?)" if close else ""


def write_params(
    overrides: list[str] | None = None,
    path: str | os.PathLike[str] = paths.PARAMS,
    conf_dir: str | os.PathLike[str] = paths.CONF_DIR,
) -> Path:
    """Rewrite ``params.yaml`` from ``conf/``, refusing a composition that does not validate."""
    from contactguard.io import write_text_atomically

    data = compose(overrides, conf_dir)
    params_from_dict(data, f"{conf_dir} composed")
    header = "# Generated from conf/ by 'contactguard config compose'. Edit conf/, not this file.\n"
    return write_text_atomically(header + yaml.safe_dump(data, sort_keys=False), path)
