libraries: [sklearn_gbm, sklearn_hist, xgboost, lightgbm]
n_threads: 2
