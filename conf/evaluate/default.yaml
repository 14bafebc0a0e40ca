# Evaluation on the unseen sessions and the gates the winner must pass to
# become the registry's champion. A gate set to null is not checked.
gates:
  min_balanced_accuracy: 0.8
  max_false_alarms_per_min: 2.0
  max_missed_share: 0.2
  max_latency_p95_ms: 1000.0
  min_kind_balanced_accuracy: null
# choose the winner among the libraries whose out-of-fold predictions on the
# offline sessions (grouped CV, as in train) pass these gates; all when none
# does. The unseen sessions are never used to choose.
cv_gates: true
events:
  merge_gap_s: 0.2
  min_duration_s: 0.1
  match_tolerance_s: 0.5
sample_threshold: 0.5
roc_points: 200
