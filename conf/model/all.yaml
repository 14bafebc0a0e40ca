libraries: [sklearn_gbm, sklearn_hist, xgboost, lightgbm]
# threads per fit (XGBoost, LightGBM, sklearn hist; sklearn's GBM has none).
# 1: the search's fits are small (a few thousand rows), and with 2 threads on
# 2 shared cores sklearn hist's tune took 121 s instead of 18 s (measured).
n_threads: 1
# train: thresholds from out-of-fold probabilities on at most this many rows
# (null: all). 15000 keeps sklearn GBM's train stage under a minute.
oof_max_rows: 15000
