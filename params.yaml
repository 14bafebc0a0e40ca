# Generated from conf/ by 'contactguard config compose'. Edit conf/, not this file.
seed: 42
mlflow:
  tracking_uri: sqlite:///mlflow.db
  experiment: contactguard
  registered_model: contactguard-collision
source:
  kind: sim
  path: data/raw/sim
  strict: false
  topics:
    fbg: /cm/fbg/wavelengths
    camera: /camera/overhead/image/compressed
    motors: /cm/motors/state
    ground_truth: /sim/ground_truth
sim:
  seed: 7
  placements: 5
vision:
  threshold: 100
  erode_px: 3
  dilate_px: 3
align:
  tolerance_s: 0.05
cv:
  k: 4
  shuffle: true
  select_by: grouped
model:
  libraries:
  - sklearn_gbm
  - sklearn_hist
  - xgboost
  - lightgbm
  n_threads: 2
tune:
  backend: local
  dask_address: ''
evaluate:
  min_balanced_accuracy: 0.8
  max_false_alarms_per_min: 2.0
runner:
  model_uri: models:/contactguard-collision@champion
  sensor_timeout_s: 0.05
  osc:
    host: 127.0.0.1
    port: 9001
    prefix: /contactguard
