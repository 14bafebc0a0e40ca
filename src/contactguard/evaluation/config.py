"""Evaluation on unseen sessions and the registry gates (group ``evaluate``)."""

from __future__ import annotations

from pydantic import Field

from contactguard.section import Section


class GatesConfig(Section):
    """What the winner must reach on the unseen sessions (vision labels) to become champion.

    A gate set to null is not checked.
    """

    min_balanced_accuracy: float | None = Field(default=0.8, ge=0, le=1)
    max_false_alarms_per_min: float | None = Field(default=2.0, ge=0)
    max_missed_share: float | None = Field(default=0.2, ge=0, le=1)
    max_latency_p95_ms: float | None = Field(default=1000.0, gt=0)
    # the weakest obstacle kind: a detector that is deaf to hands must not ship
    min_kind_balanced_accuracy: float | None = Field(default=None, ge=0, le=1)


class EventsConfig(Section):
    """How contact events are cut from a label stream and matched with alarms."""

    # label runs closer than this are one contact (a flickering camera label)
    merge_gap_s: float = Field(default=0.2, ge=0)
    # label runs shorter than this are not counted as contacts
    min_duration_s: float = Field(default=0.1, ge=0)
    # an alarm this close before a contact's onset or after its end belongs to it
    match_tolerance_s: float = Field(default=0.5, ge=0)


class EvaluateConfig(Section):
    gates: GatesConfig = GatesConfig()
    events: EventsConfig = EventsConfig()
    # the winner is the best cross-validated score among the libraries whose
    # out-of-fold (grouped) predictions on the offline sessions pass the gates
    # (metadata.json cv.out_of_fold); all of them when none does. The unseen
    # sessions still only gate. false: the best score, whatever its events.
    cv_gates: bool = True
    # sample-level accuracy, balanced accuracy and F1 threshold the probability here
    # (the classifier's own decision, as in the paper); event metrics use the
    # model's hysteresis thresholds from its metadata.json
    sample_threshold: float = Field(default=0.5, gt=0, lt=1)
    # points kept per ROC curve in reports/plots (DVC renders them)
    roc_points: int = Field(default=200, ge=10)
