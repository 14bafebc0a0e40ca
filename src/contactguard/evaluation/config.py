"""Evaluation on unseen sessions and the registry gates (group ``evaluate``)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field, field_validator

from contactguard.section import Section


class GatesConfig(Section):
    """What a library must reach out of fold to be chosen, and the winner on the
    unseen sessions to become champion (point values; event figures against
    ground truth where every session of the block recorded it).

    A gate set to null is not checked.
    """

    min_balanced_accuracy: float | None = Field(default=0.9, ge=0, le=1)
    max_false_alarms_per_min: float | None = Field(default=1.0, ge=0)
    max_missed_share: float | None = Field(default=0.02, ge=0, le=1)
    max_latency_p95_ms: float | None = Field(default=150.0, gt=0)
    # every kind (unseen: obstacle material; out of fold: placements, probe,
    # free sweeps): a detector that is deaf to hands must not ship. A kind with
    # no contact has no balanced accuracy; there its specificity (1 - alarm
    # share of free motion) must reach this and its false alarms the bound above
    min_kind_balanced_accuracy: float | None = Field(default=0.9, ge=0, le=1)


class IntervalsConfig(Section):
    """The bootstrap behind the latency and balanced-accuracy intervals (95 %)."""

    # percentile bootstrap resamples; 2000 keeps the 2.5/97.5 % ends stable to a few ms
    n_resamples: int = Field(default=2000, ge=100)
    # fixed, so that a report is the same on every run
    seed: int = 0


class EventsConfig(Section):
    """How contact events are cut from a label stream and matched with alarms."""

    # label runs closer than this are one contact (a flickering camera label)
    merge_gap_s: float = Field(default=0.2, ge=0)
    # label runs shorter than this are not counted as contacts
    min_duration_s: float = Field(default=0.1, ge=0)
    # an alarm this close before a contact's onset or after its end belongs to it
    match_tolerance_s: float = Field(default=0.5, ge=0)


class LocationConfig(Section):
    """The contact location and force figures (evaluation.location)."""

    # the CM's length: location errors are also given in % of it
    cm_length_mm: float = Field(default=35.0, gt=0)
    # force errors count true contacts above this force (N)
    force_min_n: float = Field(default=0.2, ge=0)
    # the error-by-arc-length figure's bins (mm)
    bin_mm: float = Field(default=2.5, gt=0)
    # the location error by true force: the bins' lower edges (N), the last open above
    force_bins_n: list[float] = Field(default=[0.0, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0], min_length=1)

    @field_validator("force_bins_n")
    @classmethod
    def _increasing(cls, v: list[float]) -> list[float]:
        if any(b <= a for a, b in zip(v, v[1:])) or v[0] < 0:
            raise ValueError(f"evaluate.location.force_bins_n must increase from 0 or more, got {v}")
        return v


class EvaluateConfig(Section):
    gates: GatesConfig = GatesConfig()
    location: LocationConfig = LocationConfig()
    events: EventsConfig = EventsConfig()
    intervals: IntervalsConfig = IntervalsConfig()
    # the winner is chosen among the libraries whose out-of-fold (grouped)
    # predictions on the offline sessions pass the gates (metadata.json
    # cv.out_of_fold); the best cross-validated score among all of them when
    # none does. The unseen sessions still only gate. false: the best score,
    # whatever its events.
    cv_gates: bool = True
    # the order those libraries are ranked in (a tie goes down the list, then to
    # the smaller CV spread, the faster fit, the order of model.libraries): cv,
    # the grouped CV score from tuning (highest first), or an out-of-fold event
    # figure against the vision labels (lowest first): latency_p95_ms,
    # latency_median_ms, false_alarms_per_min, missed_share. The gates already
    # bound false alarms and misses; within them the default prefers the
    # detector that warns sooner, then the CV score (docs/evaluation.md)
    rank_by: list[Literal["cv", "latency_p95_ms", "latency_median_ms", "false_alarms_per_min", "missed_share"]] = Field(
        default_factory=lambda: ["latency_p95_ms", "cv"], min_length=1
    )
    # sample-level accuracy, balanced accuracy and F1 threshold the probability here
    # (the classifier's own decision, as in the paper); event metrics use the
    # model's hysteresis thresholds from its metadata.json
    sample_threshold: float = Field(default=0.5, gt=0, lt=1)
    # points kept per ROC curve in reports/plots (DVC renders them)
    roc_points: int = Field(default=200, ge=10)
    # who may move the registry's aliases (every model is registered whatever this says):
    # auto: a workspace run (dvc repro, make run, contactguard stage evaluate) makes a
    #   winner that passes the gates champion, else candidate; a DVC experiment
    #   (dvc exp run, DVC_EXP_NAME set) moves no alias, its versions only tagged
    #   with the experiment's name
    # always: as a workspace run, in an experiment too (dvc exp run -S evaluate.promote=always)
    # never: no alias moves; promote by hand (contactguard promote VERSION)
    promote: Literal["auto", "always", "never"] = "auto"
