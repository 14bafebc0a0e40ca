libraries: [sklearn_gbm, sklearn_hist, xgboost, lightgbm]
# threads per fit (XGBoost, LightGBM, sklearn hist; sklearn's GBM has none).
# 1: the search's fits are small (a few thousand rows), and with 2 threads on
# 2 shared cores sklearn hist's tune took 121 s instead of 18 s (measured).
n_threads: 1
# train: thresholds and the out-of-fold figures the winner's choice reads
# (evaluate.cv_gates) from out-of-fold probabilities on at most this many rows;
# null: all, which the out-of-fold events need (whole sessions). Subsampled,
# no event figures are measured and no library passes the out-of-fold gates.
oof_max_rows: null
# train: the hysteresis thresholds from the out-of-fold ROC. Youden's J is
# flat near its top, so "on" is threshold_prefer_on when its J is within
# threshold_j_tolerance of the best, else the nearest threshold that is.
threshold_prefer_on: 0.6
threshold_j_tolerance: 0.01
threshold_gap: 0.2
# train: how "on" is chosen (src/contactguard/training/thresholds.py). events:
# the lowest "on" whose out-of-fold false alarms a minute of free motion
# (against the vision labels) stay within the budget below in every kind of
# offline session (placements, stylus, free sweeps); roc: Youden's J
threshold_rule: events
threshold_max_false_alarms_per_min: 0.5
# train: contact location (mm from the base) and force (N) regressors of the same
# library, fitted on the offline contact samples and shipped inside model.onnx
# (training/regression.py). A small grid, chosen by grouped CV (GroupKFold over
# placements) on at most max_rows contact rows, by the out-of-fold mean |error|.
# Small, for the 10-minute `dvc repro`: sklearn's GBM fits these one core each.
regression:
  enabled: true
  n_estimators: [150]
  max_depth: [3, 5]
  learning_rate: [0.2]
  max_rows: 4000
  fit_max_rows: 10000   # the final fit: a seeded subset of at most this many contact rows
  group_folds: 3
  select_by: mean_abs
  # one_se: the simplest configuration (a baseline alone, then fewer
  # trees x depth) within one standard error of the paired per-fold differences
  # from the smallest error; min: the smallest (docs/training.md)
  select_rule: one_se
  # kinds: trees stay a candidate only if, fitted on all but one kind of offline
  # contact (obstacle placements, stylus) and scored on it, they are no worse than
  # the baseline alone for every kind: the grouped folds never hold a kind out,
  # and trees they kept did not carry to new materials (docs/training.md); none:
  # no such check
  transfer_check: kinds
  # sqrt: the force regressor fits the force's square root (its errors grow with
  # it) and gives back the square of its clipped sum; chosen out of fold on the
  # offline contacts, every library and depth (docs/training.md); none: the force
  force_transform: sqrt
  # residual_profile: the location regressor's trees correct a smooth function
  # of the cable residuals' profile (a ridge-fitted cubic, learners/baseline.py),
  # which runs on between the places the offline contacts touched; chosen out of
  # fold on the offline contacts, every library and depth (docs/training.md);
  # without cable residuals in the inputs, none; none: the trees alone
  location_baseline: residual_profile
  baseline_degree: 3
  baseline_alpha: 1.0
  # sqrt_magnitude: the location baseline's fit weighs each row by the square
  # root of its residuals' magnitude (a graze's profile is mostly noise); chosen
  # out of fold on the offline contacts (docs/training.md); none: alike
  baseline_weight: sqrt_magnitude
  # residual_magnitude: the force regressor's trees correct the cable residuals'
  # magnitude (its square root, for the square-root target) times a ridge-fitted
  # quadratic of their profile, no intercept (learners/baseline.py), which carries
  # on in proportion beyond the largest offline force; chosen out of fold on the
  # offline contacts (docs/training.md); without cable residuals, none; none: the
  # trees alone
  force_baseline: residual_magnitude
  force_baseline_degree: 2
  # labels: the location is clipped to the span of the vision labels it was fitted
  # on (natively, in model.onnx and in the runner): the baseline's cubic run outside
  # the profiles it was fitted on placed contacts from -121 to 62 mm out of fold;
  # chosen out of fold on the offline contacts (docs/training.md); none: unclipped
  location_clip: labels
