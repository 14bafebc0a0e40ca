# The pipeline. Paths here match src/contactguard/paths.py.
# Every stage reads params.yaml (composed from conf/) and logs to MLflow.
stages:
  simulate:
    cmd: contactguard stage simulate
    deps:
      - src/contactguard/artifact.py
      - src/contactguard/config.py
      - src/contactguard/decision.py
      - src/contactguard/errors.py
      - src/contactguard/io.py
      - src/contactguard/paths.py
      - src/contactguard/section.py
      - src/contactguard/dataset/config.py
      - src/contactguard/evaluation/config.py
      - src/contactguard/learners/__init__.py
      - src/contactguard/learners/base.py
      - src/contactguard/learners/config.py
      - src/contactguard/learners/onnx_export.py
      - src/contactguard/online/config.py
      - src/contactguard/recordings/config.py
      - src/contactguard/recordings/csv_io.py
      - src/contactguard/recordings/issues.py
      - src/contactguard/recordings/mcap_io.py
      - src/contactguard/recordings/reading.py
      - src/contactguard/recordings/session.py
      - src/contactguard/recordings/tables.py
      - src/contactguard/rig
      - src/contactguard/stages/simulate.py
      - src/contactguard/tracking/config.py
      - src/contactguard/tracking/runs.py
      - src/contactguard/tuning/config.py
      - src/contactguard/vision/config.py
    params:
      - sim
    outs:
      # persist: a failed run leaves the last good output in place (writes are atomic)
      - data/raw/sim:
          persist: true
      - reports/simulate.json:
          cache: false
          persist: true

  ingest:
    cmd: contactguard stage ingest
    deps:
      - ${source.path}
      - src/contactguard/artifact.py
      - src/contactguard/config.py
      - src/contactguard/decision.py
      - src/contactguard/errors.py
      - src/contactguard/io.py
      - src/contactguard/paths.py
      - src/contactguard/section.py
      - src/contactguard/dataset/config.py
      - src/contactguard/evaluation/config.py
      - src/contactguard/learners/__init__.py
      - src/contactguard/learners/base.py
      - src/contactguard/learners/config.py
      - src/contactguard/learners/onnx_export.py
      - src/contactguard/online/config.py
      - src/contactguard/recordings/config.py
      - src/contactguard/recordings/csv_io.py
      - src/contactguard/recordings/ingest.py
      - src/contactguard/recordings/issues.py
      - src/contactguard/recordings/manifest.py
      - src/contactguard/recordings/mcap_io.py
      - src/contactguard/recordings/reading.py
      - src/contactguard/recordings/session.py
      - src/contactguard/recordings/tables.py
      - src/contactguard/rig/config.py
      - src/contactguard/stages/ingest.py
      - src/contactguard/tracking/config.py
      - src/contactguard/tracking/runs.py
      - src/contactguard/tuning/config.py
      - src/contactguard/vision/config.py
    params:
      - source
    outs:
      - data/interim:
          persist: true
      - reports/ingest.json:
          cache: false
          persist: true

  label:
    cmd: contactguard stage label
    deps:
      - data/interim
      - src/contactguard/artifact.py
      - src/contactguard/config.py
      - src/contactguard/decision.py
      - src/contactguard/errors.py
      - src/contactguard/io.py
      - src/contactguard/paths.py
      - src/contactguard/section.py
      - src/contactguard/dataset/config.py
      - src/contactguard/evaluation/config.py
      - src/contactguard/learners/__init__.py
      - src/contactguard/learners/base.py
      - src/contactguard/learners/config.py
      - src/contactguard/learners/onnx_export.py
      - src/contactguard/online/config.py
      - src/contactguard/recordings/config.py
      - src/contactguard/recordings/sessions_table.py
      - src/contactguard/rig/config.py
      - src/contactguard/stages/label.py
      - src/contactguard/tracking/config.py
      - src/contactguard/tracking/runs.py
      - src/contactguard/tuning/config.py
      - src/contactguard/vision
    params:
      - vision
    outs:
      - data/labels:
          persist: true
      - reports/label.json:
          cache: false
          persist: true
    plots:
      - reports/figures/labels.png:
          cache: false
          persist: true

  align:
    cmd: contactguard stage align
    deps:
      - data/interim
      - data/labels
      - src/contactguard/artifact.py
      - src/contactguard/config.py
      - src/contactguard/decision.py
      - src/contactguard/errors.py
      - src/contactguard/io.py
      - src/contactguard/paths.py
      - src/contactguard/section.py
      - src/contactguard/dataset
      - src/contactguard/evaluation/config.py
      - src/contactguard/learners/__init__.py
      - src/contactguard/learners/base.py
      - src/contactguard/learners/config.py
      - src/contactguard/learners/onnx_export.py
      - src/contactguard/online/config.py
      - src/contactguard/recordings/config.py
      - src/contactguard/recordings/session.py
      - src/contactguard/recordings/sessions_table.py
      - src/contactguard/rig/config.py
      - src/contactguard/stages/align.py
      - src/contactguard/tracking/config.py
      - src/contactguard/tracking/runs.py
      - src/contactguard/tuning/config.py
      - src/contactguard/vision/config.py
    params:
      - align
      - sim.cables.lever_arm_mm
      - source.topics.force
    outs:
      - data/processed:
          persist: true
      - reports/coverage.md:
          cache: false
          persist: true
      - reports/align.json:
          cache: false
          persist: true
      - reports/coverage.json:
          cache: false
          persist: true

  tune:
    matrix:
      library: ${model.libraries}
    cmd: contactguard stage tune --library ${item.library}
    deps:
      - data/processed/offline.parquet
      - data/processed/dataset.json
      - src/contactguard/artifact.py
      - src/contactguard/config.py
      - src/contactguard/decision.py
      - src/contactguard/errors.py
      - src/contactguard/io.py
      - src/contactguard/paths.py
      - src/contactguard/section.py
      - src/contactguard/dataset/config.py
      - src/contactguard/evaluation/config.py
      - src/contactguard/evaluation/evaluate.py
      - src/contactguard/evaluation/intervals.py
      - src/contactguard/evaluation/metrics.py
      - src/contactguard/learners
      - src/contactguard/online/config.py
      - src/contactguard/recordings/config.py
      - src/contactguard/rig/config.py
      - src/contactguard/stages/tune.py
      - src/contactguard/tracking/config.py
      - src/contactguard/tracking/runs.py
      - src/contactguard/training
      - src/contactguard/tuning
      - src/contactguard/vision/config.py
    params:
      - seed
      - cv
      - tune
      - model
    # cached by DVC, not committed to git: a fresh clone has no cache, so it runs
    # tune and its MLflow store gets the tuning runs and their learning curves;
    # persist: a failed rerun leaves the last good ones in place
    outs:
      - reports/tune/${item.library}.json:
          persist: true
      - reports/tune/${item.library}.md:
          persist: true
      # drawn by the top-level "Learning curves" plots below; the PNG is MLflow's copy
      - reports/plots/tune/${item.library}_learning_curves.csv:
          persist: true
      - reports/plots/tune/${item.library}_learning_curves.png:
          persist: true

  tune_table:
    # every library's tune report side by side; the deps are the reports of
    # model.libraries (tests/test_dvc_deps.py checks they match params.yaml)
    cmd: contactguard stage tune_table
    deps:
      - reports/tune/sklearn_gbm.json
      - reports/tune/sklearn_hist.json
      - reports/tune/xgboost.json
      - reports/tune/lightgbm.json
      - src/contactguard/artifact.py
      - src/contactguard/config.py
      - src/contactguard/decision.py
      - src/contactguard/errors.py
      - src/contactguard/io.py
      - src/contactguard/paths.py
      - src/contactguard/section.py
      - src/contactguard/dataset/config.py
      - src/contactguard/evaluation/config.py
      - src/contactguard/learners
      - src/contactguard/online/config.py
      - src/contactguard/recordings/config.py
      - src/contactguard/rig/config.py
      - src/contactguard/stages/tune_table.py
      - src/contactguard/tracking/config.py
      - src/contactguard/tuning/config.py
      - src/contactguard/tuning/paper_table1.py
      - src/contactguard/tuning/cv.py
      - src/contactguard/tuning/report.py
      - src/contactguard/tuning/search.py
      - src/contactguard/vision/config.py
    params:
      - model.libraries
    outs:
      # cached like the tune reports it reads (their timings change each run)
      - reports/tune/table.md:
          persist: true

  train:
    matrix:
      library: ${model.libraries}
    cmd: contactguard stage train --library ${item.library}
    deps:
      - data/processed/offline.parquet
      - data/processed/dataset.json
      - reports/tune/${item.library}.json
      - src/contactguard/artifact.py
      - src/contactguard/config.py
      - src/contactguard/decision.py
      - src/contactguard/errors.py
      - src/contactguard/io.py
      - src/contactguard/paths.py
      - src/contactguard/section.py
      - src/contactguard/dataset/config.py
      - src/contactguard/evaluation/config.py
      - src/contactguard/evaluation/evaluate.py
      - src/contactguard/evaluation/metrics.py
      - src/contactguard/evaluation/intervals.py
      - src/contactguard/learners
      - src/contactguard/online/config.py
      - src/contactguard/recordings/config.py
      - src/contactguard/rig/config.py
      - src/contactguard/stages/train.py
      - src/contactguard/tracking/config.py
      - src/contactguard/tracking/runs.py
      - src/contactguard/training
      - src/contactguard/tuning
      - src/contactguard/vision/config.py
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
      - src/contactguard/artifact.py
      - src/contactguard/config.py
      - src/contactguard/decision.py
      - src/contactguard/errors.py
      - src/contactguard/io.py
      - src/contactguard/paths.py
      - src/contactguard/section.py
      - src/contactguard/dataset/config.py
      - src/contactguard/evaluation
      - src/contactguard/learners/__init__.py
      - src/contactguard/learners/base.py
      - src/contactguard/learners/config.py
      - src/contactguard/learners/onnx_export.py
      - src/contactguard/online/config.py
      - src/contactguard/recordings/config.py
      - src/contactguard/rig/config.py
      - src/contactguard/stages/evaluate.py
      - src/contactguard/tracking
      - src/contactguard/tuning/config.py
      - src/contactguard/vision/config.py
    params:
      - evaluate
      - mlflow
      - model.libraries
    outs:
      - reports/promotion.json:
          cache: false
          persist: true
      - reports/model_card.md:
          cache: false
          persist: true
      - reports/metrics.json:
          cache: false
          persist: true
      # drawn by the top-level "ROC" plot below
      - reports/plots/evaluate/roc:
          cache: false
          persist: true
      # PNGs (also in MLflow); the top-level plots below show all but roc.png, which the ROC plot draws
      - reports/figures/evaluate:
          persist: true
    # the only DVC metrics file: what `dvc exp show` compares (README, "Configuration")
    metrics:
      - reports/summary_metrics.json:
          cache: false
          persist: true

# `dvc plots show`: each figure once, drawn with no network (README, "Configuration"). Learning curves like the
# paper's Fig. 3: held-out log-loss against boosting iteration, one per library (a library
# left out of model.libraries has none); the unseen sessions' ROC, every library in one;
# evaluate's PNG figures; the label stage's labels.png is declared in its stage.
plots:
  - ROC on the unseen sessions:
      template: simple
      x: fpr
      x_label: false positive rate
      y_label: true positive rate
      y:
        reports/plots/evaluate/roc/sklearn_gbm.json: tpr
        reports/plots/evaluate/roc/sklearn_hist.json: tpr
        reports/plots/evaluate/roc/xgboost.json: tpr
        reports/plots/evaluate/roc/lightgbm.json: tpr
  - reports/figures/evaluate/confusion.png
  - reports/figures/evaluate/per_kind.png
  - reports/figures/evaluate/timeline_sklearn_gbm.png
  - reports/figures/evaluate/timeline_sklearn_hist.png
  - reports/figures/evaluate/timeline_xgboost.png
  - reports/figures/evaluate/timeline_lightgbm.png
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
