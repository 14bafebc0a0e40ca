"""The online runner: stream in, OSC out (group ``runner``)."""

from __future__ import annotations

from pydantic import Field

from contactguard.config import Section


class OscConfig(Section):
    host: str = "127.0.0.1"
    port: int = Field(default=9001, ge=1, le=65535)
    prefix: str = "/contactguard"


class RunnerConfig(Section):
    model_uri: str = Field(min_length=1)
    osc: OscConfig = OscConfig()
    sensor_timeout_s: float = Field(gt=0)
