"""Vision labelling of overhead frames (config group ``vision``)."""

from __future__ import annotations

from pydantic import Field

from contactguard.config import Section


class VisionConfig(Section):
    threshold: int = Field(ge=0, le=255)
    erode_px: int = Field(ge=1)
    dilate_px: int = Field(ge=1)
