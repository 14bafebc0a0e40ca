"""The simulated rig (config group ``sim``)."""

from __future__ import annotations

from pydantic import Field

from contactguard.config import Section


class SimConfig(Section):
    seed: int = Field(ge=0)
    placements: int = Field(ge=1)
