"""The ``mlflow`` section of params.yaml: where runs and the registry live."""

from __future__ import annotations

import os

from pydantic import Field

from contactguard.section import Section


class MlflowConfig(Section):
    tracking_uri: str = "sqlite:///mlflow.db"
    experiment: str = Field(min_length=1)
    registered_model: str = Field(min_length=1)

    def resolved_tracking_uri(self) -> str:
        """``MLFLOW_TRACKING_URI`` wins over the configured one."""
        return os.environ.get("MLFLOW_TRACKING_URI") or self.tracking_uri
