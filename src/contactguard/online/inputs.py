"""What a model needs from the stream beyond the FBG channels, checked at load time.

The live sensor packets (UDP, OSC, LSL) carry FBG channels only, so a model
trained with actuation inputs (``align.features.actuation``) cannot be fed
live: ``contactguard run`` refuses it before the runner starts, not at the
first packet. A recording carries its motor topic, which ``sonify`` and
``demo`` replay beside the samples (``online.motors``).
"""

from __future__ import annotations

from contactguard.dataset.features import as_spec
from contactguard.errors import ModelError
from contactguard.artifact import ModelArtifact


def require_stream_inputs(model: ModelArtifact, stream: str) -> None:
    """Refuse ``model`` when its feature spec needs inputs the live ``stream`` does not carry.

    ``stream`` names the source in the message, e.g. ``"runner.stream.kind=udp"``.
    """
    spec = as_spec(model.features)
    if spec.actuation:
        raise ModelError(
            f"model {model.uri} needs actuation inputs ({', '.join(spec.actuation_signals)}) but {stream} carries FBG channels only; "
            "use a model trained with align.features.actuation=false, or replay a recording with its motors (contactguard sonify)"
        )
