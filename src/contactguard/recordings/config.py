"""Where recordings come from and how to read them (config group ``source``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from contactguard.section import Section


class TopicsConfig(Section):
    """Which MCAP topic holds which stream."""

    fbg: str = "/cm/fbg/wavelengths"
    camera: str = "/camera/overhead/image/compressed"
    motors: str = "/cm/motors/state"
    ground_truth: str = "/sim/ground_truth"
    # The contact force label (``force_n``, N): the simulator's ground truth carries it;
    # null: the recordings have none, and no force model is trained. Only the
    # ground-truth topic (and a CSV session's ground_truth.csv) is read for it so far.
    force: str | None = "/sim/ground_truth"

    @model_validator(mode="after")
    def _force_from_ground_truth(self) -> TopicsConfig:
        if self.force is not None and self.force != self.ground_truth:
            raise ValueError(
                f"force: {self.force!r} is not the ground-truth topic {self.ground_truth!r}; only the force_n field of "
                "the ground-truth topic is read as the force label so far: set source.topics.force to it, or null for none"
            )
        return self


class SourceConfig(Section):
    """``kind: sim`` reads the simulate stage's output (data/raw/sim); ``kind: folder``
    reads MCAP files and CSV session folders under ``path`` (docs/recordings.md)."""

    kind: Literal["sim", "folder"]
    path: str = Field(min_length=1)
    # Refuse, instead of repairing, anything a reader would repair (a truncated file included),
    # but the fill of short runs of lost peaks that fill_nan_max_samples asks for.
    strict: bool = False
    topics: TopicsConfig = TopicsConfig()
    # The file at the root of `path` that supplies or overrides role/material/placement_id.
    manifest: str = Field(default="manifest.csv", min_length=1)
    # Names of the FBG values in recordings that do not name them (ROS 2 arrays, foreign JSON).
    channel_names: list[str] = Field(
        default_factory=lambda: [f"f{f}_n{n}" for f in range(3) for n in range(3)], min_length=1
    )
    # Runs of at most this many lost peaks hold the last valid value; longer runs stay NaN.
    fill_nan_max_samples: int = Field(default=5, ge=0)
    # Every image gets a structural check (PNG chunk CRCs, JPEG end marker); true adds a
    # full decode (1 to 4 ms per 320x240 frame), which label would otherwise find.
    verify_images: bool = False
