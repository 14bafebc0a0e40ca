"""Evaluation on unseen sessions and the registry gates (group ``evaluate``)."""

from __future__ import annotations

from pydantic import Field

from contactguard.config import Section


class EvaluateConfig(Section):
    min_balanced_accuracy: float = Field(ge=0, le=1)
    max_false_alarms_per_min: float = Field(ge=0)
