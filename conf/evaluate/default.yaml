# Evaluation on the unseen sessions and the gates a library must pass out of
# fold to be chosen and on the unseen sessions to become the registry's
# champion (issue 12, item 5). A gate set to null is not checked.
gates:
  min_balanced_accuracy: 0.9
  max_false_alarms_per_min: 1.0
  max_missed_share: 0.02
  max_latency_p95_ms: 150.0
  # every kind; a kind without contact (free sweeps) is held to specificity
  # (1 - alarm share of free motion) >= this and to max_false_alarms_per_min
  min_kind_balanced_accuracy: 0.9
# choose the winner among the libraries whose out-of-fold predictions on the
# offline sessions (grouped CV, as in train) pass these gates; all when none
# does. The unseen sessions are never used to choose.
cv_gates: true
# the order those libraries are ranked in (a tie goes down the list): the
# out-of-fold p95 detection latency against the vision labels (shortest first),
# then the grouped CV score from tuning (best first). Also: latency_median_ms,
# false_alarms_per_min, missed_share (lowest first). The gates bound false alarms
# and misses; within them the detector that warns sooner wins (docs/evaluation.md)
rank_by: [latency_p95_ms, cv]
events:
  merge_gap_s: 0.2
  min_duration_s: 0.1
  match_tolerance_s: 0.5
# 95 % intervals: latency bootstrapped over events, balanced accuracy over
# sessions (Wilson and exact Poisson intervals need no resampling)
intervals:
  n_resamples: 2000
  seed: 0
# contact location and force (evaluation/location.py): errors in % of the CM's
# length; force errors on true contacts above force_min_n (and the location
# there too, ground_truth_above_force_min); the figure's bins; the location
# error by true force, from these lower edges (N), the last open above
location:
  cm_length_mm: 35.0
  force_min_n: 0.2
  bin_mm: 2.5
  force_bins_n: [0.0, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0]
sample_threshold: 0.5
roc_points: 200
# who moves the aliases champion/candidate (every model is registered anyway):
# auto = a workspace run (dvc repro, make run) does, a DVC experiment (dvc exp
# run) does not; always = experiments too; never = only 'contactguard promote'
promote: auto
