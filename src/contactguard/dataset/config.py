"""Time alignment of FBG samples with camera labels (config group ``align``)."""

from __future__ import annotations

from pydantic import Field

from contactguard.config import Section


class AlignConfig(Section):
    tolerance_s: float = Field(gt=0)
