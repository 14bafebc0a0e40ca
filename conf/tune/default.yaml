# A reduced version of the paper's search, sized so that `make run` stays
# quick with four libraries on two cores; experiment=paper runs the full one.
backend: local          # or dask
dask_address: ""        # empty: a LocalCluster of dask_workers for the stage
dask_workers: 2
local_workers: 2         # backend local: fits at once (threads); also train's out-of-fold folds
max_rows: 4000          # tune on a seeded random subset of the offline rows (null: all)
stage1:                 # the paper: n_estimators {100,250,500} x max_depth {3,5,7}
  n_estimators: [50, 100]
  max_depth: [3, 5]
  learning_rate: 0.1
  max_features: all
  subsample: 1.0
stage2:                 # the paper's Table 1 grid, in full
  learning_rate: [0.2, 0.6, 1.0]
  max_features: [all, log2]
  subsample: [1.0, 0.2]
curves:                 # the paper's Fig. 3 (over the chosen number of iterations)
  enabled: true
  learning_rates: [1.0, 0.8, 0.6, 0.4, 0.2]
  subsamples: [1.0, 0.2]
  n_estimators: null
