"""The sensor layout a model was trained on against the stream it is fed.

The model itself is loaded (from a folder or the registry, sha256 verified) by
:func:`contactguard.artifact.load`.
"""

from __future__ import annotations

from contactguard.artifact import ModelArtifact
from contactguard.errors import ModelError


STREAM_LAYOUT_FIX = "use a model trained on this sensor layout or fix runner.stream.channel_names"
RECORDING_LAYOUT_FIX = (
    "replay it with a model trained on its layout ('contactguard models' lists them), or replay a recording "
    "of the model's layout (a recording that does not name its channels takes source.channel_names)"
)


def check_layout(model: ModelArtifact, stream_channels: list[str], where: str = "the stream", fix: str = STREAM_LAYOUT_FIX) -> None:
    """Refuse a model trained on another sensor layout (channel names and order);
    ``fix`` ends the message (:data:`RECORDING_LAYOUT_FIX` for a replay)."""
    if list(stream_channels) == list(model.channel_names):
        return
    m, s = list(model.channel_names), list(stream_channels)
    if sorted(m) == sorted(s):
        why = "the same channels in another order"
    elif len(m) != len(s):
        why = f"{len(m)} channels against {len(s)}"
    else:
        why = f"channels differ (model has {sorted(set(m) - set(s))}, stream has {sorted(set(s) - set(m))})"
    raise ModelError(
        f"model {model.uri} expects channels {','.join(m)} but {where} has {','.join(s)} ({why}); {fix}"
    )


def check_features(model: ModelArtifact) -> ModelArtifact:
    """Refuse, at load and naming the model, a feature spec its own channels
    cannot feed (the transform would otherwise fail with a training key's name)."""
    from contactguard.dataset.features import as_spec, make_transform
    from contactguard.errors import DatasetError

    name = model.name
    try:
        spec = as_spec(model.features)
        ref = spec.reference_wavelength_nm
        if ref is not None and len(ref) != len(model.channel_names):
            raise ModelError(
                f"model {name}: its metadata gives {len(ref)} reference wavelengths for its {len(model.channel_names)} "
                f"channels ({','.join(model.channel_names)}), so its features cannot be computed; re-train it "
                "(dvc repro) or use another model ('contactguard models' lists them)"
            )
        make_transform(spec, model.channel_names)
    except DatasetError as err:
        raise ModelError(f"model {name}: its feature spec cannot be applied to its channels ({err}); re-train it (dvc repro) or use another model") from None
    return model
