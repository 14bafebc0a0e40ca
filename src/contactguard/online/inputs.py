"""What a model needs from the stream beyond the FBG channels, checked at load time.

A model trained with actuation inputs (``align.features.actuation``) needs
the motor state beside the FBG samples (``online.motors``): a recording's
motor topic (``run --replay``, ``sonify``, ``demo``), motor packets beside the
FBG packets (``udp``) or motor messages (``osc``). A Lab Streaming Layer
inlet carries FBG channels only, so ``contactguard run`` refuses such a model
on it before the runner starts, not at the first sample.
"""

from __future__ import annotations

from contactguard.dataset.features import as_spec
from contactguard.errors import ModelError
from contactguard.artifact import ModelArtifact

# the stream kinds that can carry a motor state
MOTOR_STREAMS = ("udp", "osc", "replay")


def require_stream_inputs(model: ModelArtifact, kind: str) -> None:
    """Refuse ``model`` when its feature spec needs inputs that a ``kind``
    stream (``runner.stream.kind``) does not carry."""
    spec = as_spec(model.features)
    if spec.actuation and kind not in MOTOR_STREAMS:
        raise ModelError(
            f"model {model.uri} needs actuation inputs ({', '.join(spec.actuation_signals)}) but runner.stream.kind={kind} carries FBG channels only; "
            f"use runner.stream.kind {' or '.join(MOTOR_STREAMS)} with the motor state (docs/online.md), or a model trained with align.features.actuation=false"
        )
