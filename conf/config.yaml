# The root of the configuration. params.yaml is this, composed:
#   contactguard config compose          (rewrite params.yaml)
#   dvc exp run -S sim.placements=8      (DVC composes with overrides)
defaults:
  - _self_
  - source: sim
  - sim: default
  - vision: default
  - align: default
  - cv: default
  - model: all
  - tune: default
  - evaluate: default
  - runner: default
  - experiment: null

seed: 42

mlflow:
  # MLFLOW_TRACKING_URI overrides this
  tracking_uri: sqlite:///mlflow.db
  experiment: contactguard
  registered_model: contactguard-collision
