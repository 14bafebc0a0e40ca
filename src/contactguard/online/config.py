"""The online runner: stream in, OSC out, sound (group ``runner``)."""

from __future__ import annotations

import ipaddress
from typing import Literal

from pydantic import Field, field_validator, model_validator

from contactguard.section import Section

DEFAULT_CHANNELS = [f"f{f}_n{n}" for f in range(3) for n in range(3)]


class OscConfig(Section):
    """Where the runner sends its OSC messages (plain messages, no bundles)."""

    host: str = "127.0.0.1"
    port: int = Field(default=9001, ge=1, le=65535)
    prefix: str = "/contactguard"

    @field_validator("prefix")
    @classmethod
    def _prefix_is_an_osc_address(cls, v: str) -> str:
        if not v.startswith("/") or v.endswith("/") or " " in v:
            raise ValueError("must start with '/', not end with '/', and hold no spaces")
        return v


class StreamConfig(Section):
    """Where FBG samples come from.

    ``udp``: the binary packet of docs/online.md on ``host:port``; ``osc``:
    ``<address>`` with one float per channel on ``host:port``; ``replay``: a
    recorded session (MCAP file or CSV folder) at ``replay_speed`` times real
    speed (0 = as fast as possible); ``lsl``: a Lab Streaming Layer inlet
    (optional extra ``lsl``) resolved by ``lsl_name``.
    """

    kind: Literal["udp", "osc", "replay", "lsl"] = "udp"
    host: str = "127.0.0.1"
    port: int = Field(default=9000, ge=0, le=65535)
    # The stream's sensor layout (udp and osc packets carry values, not names).
    channel_names: list[str] = Field(default_factory=lambda: list(DEFAULT_CHANNELS), min_length=1)
    # Sender addresses accepted; empty accepts any.
    allow_from: list[str] = Field(default_factory=list)
    osc_address: str = "/contactguard/fbg"
    # a model with actuation inputs: the rig's motors, in the order a motor
    # state lists them (every position, then every tension: docs/online.md),
    # sent as CGMO packets (udp) or to osc_motor_address (osc)
    motor_names: list[str] = Field(default_factory=lambda: ["left", "right"], min_length=1)
    osc_motor_address: str = "/contactguard/motors"
    replay_path: str | None = None
    replay_speed: float = Field(default=1.0, ge=0)
    lsl_name: str = "contactguard-fbg"
    # device time must advance with the runner's own clock: a step backwards, or
    # one this much beyond the runner's, is a clock jump (a new segment)
    max_clock_jump_s: float = Field(default=2.0, gt=0)
    # a live source: after each wait's start, poll without blocking for up to
    # this long before blocking for the rest of the wait (0: always block).
    # Spinning keeps the runner's core and caches warm between samples (the
    # features and model p99 inside the 1 kHz loop: docs/online.md) at the
    # cost of that core: set it a little above the sample period on a rig PC
    # with a core to spare, e.g. 0.002 at 1 kHz
    busy_poll_s: float = Field(default=0.0, ge=0, le=1.0)
    # a live source, after a motor state: poll without blocking for up to this
    # long for the FBG sample that follows it (a bridge sends the two back to
    # back), so the core does not go to sleep for the few microseconds between
    # them and wake cold for the sample (0: block as after any other packet)
    motor_poll_s: float = Field(default=0.0005, ge=0, le=1.0)

    @field_validator("allow_from")
    @classmethod
    def _addresses(cls, v: list[str]) -> list[str]:
        for a in v:
            try:
                ipaddress.ip_address(a)
            except ValueError:
                raise ValueError(f"{a!r} is not an IP address; give the sender's address, e.g. 192.168.1.20") from None
        return v

    @field_validator("channel_names", "motor_names")
    @classmethod
    def _unique(cls, v: list[str]) -> list[str]:
        if len(set(v)) != len(v):
            raise ValueError("names must be unique")
        return v


class ThresholdsConfig(Section):
    """Hysteresis used only when the model carries no thresholds of its own."""

    on: float = Field(default=0.6, ge=0, le=1)
    off: float = Field(default=0.4, ge=0, le=1)
    min_hold_s: float = Field(default=0.25, ge=0)

    @model_validator(mode="after")
    def _ordered(self) -> ThresholdsConfig:
        if self.off > self.on:
            raise ValueError("off must not exceed on")
        return self


class PlausibilityConfig(Section):
    """Samples outside the wavelength range the training data saw (stored with
    the model), widened by ``margin_nm``, are dropped; ``fault_after_samples``
    of them in a row report the sensor faulty (``/sensor 2``)."""

    margin_nm: float = Field(default=2.0, ge=0)
    fault_after_samples: int = Field(default=10, ge=1)


class SoundConfig(Section):
    """The built-in sonification (WAV render and live playback)."""

    sample_rate_hz: int = Field(default=22050, ge=8000, le=192000)
    silent_below: float = Field(default=0.3, ge=0, lt=1)
    tone_low_hz: float = Field(default=440.0, gt=0)
    tone_high_hz: float = Field(default=880.0, gt=0)
    pulse_low_hz: float = Field(default=2.0, gt=0)
    pulse_high_hz: float = Field(default=10.0, gt=0)
    gain: float = Field(default=0.3, gt=0, le=1)
    # a model with a location regressor: the alarm's stereo position runs from
    # the left (the CM's base) to the right (this arc length, the tip)
    pan_length_mm: float = Field(default=35.0, gt=0)


class RunnerConfig(Section):
    # models:/<name>@<alias>, models:/<name>/<version>, or a models/<library>/ folder
    model_uri: str = Field(min_length=1)
    # auto: the fastest of the numba walks, the numpy walk and ONNX Runtime
    # that reproduces ONNX Runtime within 1e-6 (docs/online.md)
    predictor: Literal["auto", "numba", "numpy", "onnxruntime"] = "auto"
    osc: OscConfig = OscConfig()
    stream: StreamConfig = StreamConfig()
    # a sensor silent longer than this is reported lost
    sensor_timeout_s: float = Field(default=0.05, gt=0)
    heartbeat_hz: float = Field(default=10.0, gt=0, le=1000)
    # state and sensor status are repeated this often besides every change
    status_repeat_s: float = Field(default=1.0, gt=0)
    thresholds: ThresholdsConfig = ThresholdsConfig()
    plausibility: PlausibilityConfig = PlausibilityConfig()
    sound: SoundConfig = SoundConfig()
    # where `contactguard demo` writes its WAV and plot
    demo_dir: str = "reports/demo"
