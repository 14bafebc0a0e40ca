"""Where recordings come from and how to read them (config group ``source``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from contactguard.config import Section


class TopicsConfig(Section):
    fbg: str = "/cm/fbg/wavelengths"
    camera: str = "/camera/overhead/image/compressed"
    motors: str = "/cm/motors/state"
    ground_truth: str = "/sim/ground_truth"


class SourceConfig(Section):
    kind: Literal["sim", "folder"]
    path: str = Field(min_length=1)
    strict: bool = False
    topics: TopicsConfig = TopicsConfig()
