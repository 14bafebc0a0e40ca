"""What a model needs from the stream beyond the FBG channels, checked at load time.

A model trained with actuation inputs (``align.features.actuation``) needs
the motor state beside the FBG samples (``online.motors``): a recording's
motor topic (``run --replay``, ``sonify``, ``demo``), motor packets beside the
FBG packets (``udp``) or motor messages (``osc``). A Lab Streaming Layer
inlet carries FBG channels only, so ``contactguard run`` refuses such a model
on it before the runner starts, not at the first sample. Where only the
location and force regressors read the motor state
(``actuation_for: regressors``), nothing is refused: the detector runs on
FBG alone, and the runner says that location needs the motor state.
"""

from __future__ import annotations

from contactguard.dataset.features import as_spec
from contactguard.errors import ModelError
from contactguard.artifact import ModelArtifact

# the stream kinds that can carry a motor state
MOTOR_STREAMS = ("udp", "osc", "replay")


def require_stream_inputs(model: ModelArtifact, kind: str) -> list[str]:
    """Refuse ``model`` when its detector needs inputs that a ``kind`` stream
    (``runner.stream.kind``) does not carry; the notes to print when only its
    location and force regressors read the motor state."""
    spec = as_spec(model.features)
    if spec.regressor_actuation:
        if kind not in MOTOR_STREAMS:
            return [f"location and force read the motor state, which runner.stream.kind={kind} does not carry: the alarm sounds, /location and /force are not sent"]
        how = {"udp": "as CGMO packets beside the FBG packets", "osc": "to runner.stream.osc_motor_address", "replay": "from the recording's motor topic"}[kind]
        return [f"location and force read the motor state ({', '.join(spec.actuation_signals)}) {how}: without it the alarm sounds, /location and /force are not sent"]
    if spec.actuation and kind not in MOTOR_STREAMS:
        raise ModelError(
            f"model {model.uri} needs actuation inputs ({', '.join(spec.actuation_signals)}) but runner.stream.kind={kind} carries FBG channels only; "
            f"use runner.stream.kind {' or '.join(MOTOR_STREAMS)} with the motor state (docs/online.md), or a model trained with align.features.actuation=false"
        )
    return []
