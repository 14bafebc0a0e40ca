# @package _global_
# A tiny dataset for smoke tests and trying things out.
sim:
  placements: 2
  offline_free_duration_s: 30.0
  # one short session per kind (the default unseen set is 31 minutes)
  unseen:
  - {material: gelatin, count: 1, duration_s: 40.0}
  - {material: foam, count: 1, duration_s: 40.0}
  - {material: abs, count: 2, duration_s: 20.0}
  - {material: hand, count: 1, duration_s: 40.0}
# tune and train: a tiny search on a few rows
model:
  regression:
    n_estimators: [30]
    max_depth: [3]
    learning_rate: [0.3]
    max_rows: 1500
tune:
  max_rows: 1500
  stage1:
    n_estimators: [20]
    max_depth: [3]
  stage2:
    learning_rate: [0.2, 0.6]
    max_features: [all, log2]
    subsample: [1.0]
  curves:
    learning_rates: [1.0, 0.2]
    subsamples: [1.0]
