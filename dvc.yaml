# The pipeline. Paths here match src/contactguard/paths.py.
# Every stage reads params.yaml (composed from conf/) and logs to MLflow.
stages:
  simulate:
    cmd: contactguard stage simulate
    deps:
      - src/contactguard/rig
      - src/contactguard/recordings
    params:
      - sim
    outs:
      - data/raw/sim
    metrics:
      - reports/simulate.json:
          cache: false

  ingest:
    cmd: contactguard stage ingest
    deps:
      - ${source.path}
      - src/contactguard/recordings
    params:
      - source
    outs:
      - data/interim
    metrics:
      - reports/ingest.json:
          cache: false

  label:
    cmd: contactguard stage label
    deps:
      - data/interim
      - src/contactguard/vision
    params:
      - vision
    outs:
      - data/labels
    metrics:
      - reports/label.json:
          cache: false

  align:
    cmd: contactguard stage align
    deps:
      - data/interim
      - data/labels
      - src/contactguard/dataset
    params:
      - align
    outs:
      - data/processed
    metrics:
      - reports/align.json:
          cache: false

  tune:
    matrix:
      library: ${model.libraries}
    cmd: contactguard stage tune --library ${item.library}
    deps:
      - data/processed/offline.parquet
      - src/contactguard/learners
      - src/contactguard/tuning
    params:
      - seed
      - cv
      - tune
      - model
    metrics:
      - reports/tune/${item.library}.json:
          cache: false

  train:
    matrix:
      library: ${model.libraries}
    cmd: contactguard stage train --library ${item.library}
    deps:
      - data/processed/offline.parquet
      - reports/tune/${item.library}.json
      - src/contactguard/learners
    params:
      - seed
      - model
    outs:
      - models/${item.library}

  evaluate:
    cmd: contactguard stage evaluate
    deps:
      - data/processed/unseen.parquet
      - models
      - reports/tune
      - src/contactguard/evaluation
    params:
      - evaluate
      - mlflow
    metrics:
      - reports/metrics.json:
          cache: false
