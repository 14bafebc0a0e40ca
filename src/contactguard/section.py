"""The base of every config section model (kept apart from ``config`` so that
each package's config module can be imported on its own, without a cycle)."""

from pydantic import BaseModel, ConfigDict


class Section(BaseModel):
    """Unknown keys are errors; values are frozen."""

    model_config = ConfigDict(extra="forbid", frozen=True)
