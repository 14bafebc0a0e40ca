# The pipeline. Paths here match src/contactguard/paths.py.
# Every stage reads params.yaml (composed from conf/) and logs to MLflow.
stages:
  simulate:
    cmd: contactguard stage simulate
    deps:
      - src/contactguard/rig
      - src/contactguard/recordings
      - src/contactguard/stages/simulate.py
    params:
      - sim
    outs:
      # persist: a failed run leaves the last good output in place (writes are atomic)
      - data/raw/sim:
          persist: true
    metrics:
      - reports/simulate.json:
          cache: false

  ingest:
    cmd: contactguard stage ingest
    deps:
      - ${source.path}
      - src/contactguard/recordings
      - src/contactguard/stages/ingest.py
    params:
      - source
    outs:
      - data/interim:
          persist: true
    metrics:
      - reports/ingest.json:
          cache: false

  label:
    cmd: contactguard stage label
    deps:
      - data/interim
      - src/contactguard/vision
      - src/contactguard/stages/label.py
    params:
      - vision
    outs:
      - data/labels:
          persist: true
    metrics:
      - reports/label.json:
          cache: false
    plots:
      - reports/figures/labels.png:
          cache: false

  align:
    cmd: contactguard stage align
    deps:
      - data/interim
      - data/labels
      - src/contactguard/dataset
      - src/contactguard/stages/align.py
    params:
      - align
      - sim.cables.lever_arm_mm
    outs:
      - data/processed:
          persist: true
      - reports/coverage.md:
          cache: false
    metrics:
      - reports/align.json:
          cache: false
      - reports/coverage.json:
          cache: false

  tune:
    matrix:
      library: ${model.libraries}
    cmd: contactguard stage tune --library ${item.library}
    deps:
      - data/processed/offline.parquet
      - data/processed/dataset.json
      - src/contactguard/learners
      - src/contactguard/tuning
      - src/contactguard/stages/tune.py
    params:
      - seed
      - cv
      - tune
      - model
    metrics:
      - reports/tune/${item.library}.json:
          cache: false
    outs:
      - reports/tune/${item.library}.md:
          cache: false
    plots:
      - reports/plots/tune/${item.library}_learning_curves.csv:
          cache: false
          x: iteration
          x_label: boosting iteration
          y_label: held-out log-loss
      - reports/plots/tune/${item.library}_learning_curves.png:
          cache: false

  train:
    matrix:
      library: ${model.libraries}
    cmd: contactguard stage train --library ${item.library}
    deps:
      - data/processed/offline.parquet
      - data/processed/dataset.json
      - reports/tune/${item.library}.json
      - src/contactguard/learners
      - src/contactguard/tuning
      - src/contactguard/stages/train.py
      - src/contactguard/decision.py
      - src/contactguard/evaluation/config.py
      - src/contactguard/evaluation/evaluate.py
      - src/contactguard/evaluation/metrics.py
      - src/contactguard/evaluation/intervals.py
    params:
      - seed
      - cv
      - model
      - evaluate.events
      - evaluate.intervals
      - evaluate.sample_threshold
    outs:
      - models/${item.library}:
          persist: true

  evaluate:
    cmd: contactguard stage evaluate
    deps:
      - data/processed/unseen.parquet
      - models
      - reports/tune
      - src/contactguard/evaluation
      - src/contactguard/decision.py
      - src/contactguard/tracking/registry.py
    params:
      - evaluate
      - mlflow
      - model.libraries
    outs:
      - reports/promotion.json:
          cache: false
      - reports/model_card.md:
          cache: false
    metrics:
      - reports/metrics.json:
          cache: false
    plots:
      - reports/plots/evaluate/roc:
          cache: false
          template: simple
          x: fpr
          y: tpr
          x_label: false positive rate
          y_label: true positive rate
      - reports/figures/evaluate

# Learning curves like the paper's Fig. 3: held-out log-loss against boosting iteration
# (`dvc plots show`). One per library; a library left out of model.libraries has none.
plots:
  - Learning curves sklearn_gbm:
      template: linear
      x: iteration
      x_label: boosting iteration
      y_label: held-out log-loss
      y:
        reports/plots/tune/sklearn_gbm_learning_curves.csv: [lr1_ss1, lr0.8_ss1, lr0.6_ss1, lr0.4_ss1, lr0.2_ss1, lr1_ss0.2, lr0.8_ss0.2, lr0.6_ss0.2, lr0.4_ss0.2, lr0.2_ss0.2]
  - Learning curves sklearn_hist:
      template: linear
      x: iteration
      x_label: boosting iteration
      y_label: held-out log-loss
      y:
        reports/plots/tune/sklearn_hist_learning_curves.csv: [lr1_ss1, lr0.8_ss1, lr0.6_ss1, lr0.4_ss1, lr0.2_ss1, lr1_ss0.2, lr0.8_ss0.2, lr0.6_ss0.2, lr0.4_ss0.2, lr0.2_ss0.2]
  - Learning curves xgboost:
      template: linear
      x: iteration
      x_label: boosting iteration
      y_label: held-out log-loss
      y:
        reports/plots/tune/xgboost_learning_curves.csv: [lr1_ss1, lr0.8_ss1, lr0.6_ss1, lr0.4_ss1, lr0.2_ss1, lr1_ss0.2, lr0.8_ss0.2, lr0.6_ss0.2, lr0.4_ss0.2, lr0.2_ss0.2]
  - Learning curves lightgbm:
      template: linear
      x: iteration
      x_label: boosting iteration
      y_label: held-out log-loss
      y:
        reports/plots/tune/lightgbm_learning_curves.csv: [lr1_ss1, lr0.8_ss1, lr0.6_ss1, lr0.4_ss1, lr0.2_ss1, lr1_ss0.2, lr0.8_ss0.2, lr0.6_ss0.2, lr0.4_ss0.2, lr0.2_ss0.2]
