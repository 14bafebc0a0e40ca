# @package _global_
# The paper's full search (Results, Table 1, Fig. 3): k-fold with k=4 over
# n_estimators {100,250,500} x max_depth {3,5,7}, then learning_rate
# {0.2,0.6,1} x max_features {all,log2} x subsample {1,0.2} at the chosen
# pair, on every offline row; learning curves over 500 iterations.
# With sklearn's GradientBoostingClassifier this takes tens of minutes.
# the paper's offline protocol: the oval at five places, no stylus sessions, no free sweeps
sim:
  offline_probe_sessions: 0
  offline_free_sessions: 0
model:
  oof_max_rows: null
cv:
  k: 4
  shuffle: true
  select_by: kfold   # the paper chose by shuffled k-fold; the default chooses by placement
evaluate:
  rank_by: [cv]      # the paper chose by accuracy alone
tune:
  max_rows: null
  stage1:
    n_estimators: [100, 250, 500]
    max_depth: [3, 5, 7]
    learning_rate: 0.1
    max_features: all
    subsample: 1.0
  stage2:
    learning_rate: [0.2, 0.6, 1.0]
    max_features: [all, log2]
    subsample: [1.0, 0.2]
  curves:
    enabled: true
    learning_rates: [1.0, 0.8, 0.6, 0.4, 0.2]
    subsamples: [1.0, 0.2]
    n_estimators: 500
# the paper's features: the 9 raw wavelengths (the default is the shape profile), FBG only
align:
  features:
    raw: true
    shape: false
    actuation: false
    temporal:
      lags_ms: []   # per sample, as the paper
