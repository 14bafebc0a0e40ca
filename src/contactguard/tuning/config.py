"""Cross-validation (group ``cv``) and hyper-parameter search (group ``tune``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from contactguard.config import Section


class CVConfig(Section):
    k: int = Field(ge=2)
    shuffle: bool = True
    select_by: Literal["grouped", "kfold"] = "grouped"


class TuneConfig(Section):
    backend: Literal["local", "dask"] = "local"
    dask_address: str = ""
