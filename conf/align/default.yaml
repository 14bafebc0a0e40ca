# Alignment of FBG samples with camera labels (the `align` stage); see docs/labels.md.
tolerance_s: 0.05         # a sample with no valid frame this close is dropped
direction: nearest        # nearest frame (frames are instants); or backward
offset:                   # camera clock offset/drift by cross-correlation
  estimate: true
  max_lag_s: 0.5
  coarse_step_s: 0.005
  fine_step_s: 0.0005
  poly_degree: 3         # image signal fitted by a cubic in the FBG signal
  min_correlation: 0.8    # below this R the estimate is refused (fixed_offset_s)
  drift: true
  drift_windows: 4
  drift_search_s: 0.05
  max_drift_ppm: 1000.0
  fixed_offset_s: 0.0     # used when estimate is false or the signals do not correlate
features:                 # per-sample features (dataset.features); see docs/labels.md
  # default: the scale-free bending profile, which generalises to new placements
  # (leave-one-placement-out 0.93 vs 0.79 for the paper's raw wavelengths);
  # the paper's features: raw true, shape false
  raw: false              # the paper's 9 wavelengths, nm
  differential: false     # per channel, common-mode-free strain, ppm
  bending: false          # per node, bending vector x/y, ppm
  shape: true             # per node, bending vector / profile norm, plus the norm (bend_norm_ppm)
  shape_eps_ppm: 300.0    # keeps the profile finite near straight
  fibre_angles_deg: []    # empty: evenly spaced
  reference_wavelength_nm: null  # per channel, nm; null: fitted from the offline sessions' start
  temporal:               # causal changes over the last lags (dataset.temporal); see docs/labels.md
    lags_ms: [20, 50, 100, 250]   # x(t) - x(latest sample at or before t - lag); empty: off (docs/labels.md: chosen by grouped CV and out-of-fold events)
    of: shape             # the base features: shape (needs shape: true) or bending (needs bending: true)
    max_gap_ms: null      # a longer gap restarts the window; null: twice the largest lag
  # actuation inputs (docs/labels.md): the latest motor state per sample. The detector
  # stays FBG-only, as in the paper (neither grouped CV nor out-of-fold events improve
  # with them); the location and force regressors read the cable residuals, which cut
  # their out-of-fold error 3.3 -> 1.65 mm and 0.42 -> 0.14 N (docs/evaluation.md).
  # Recordings without motors or free sweeps: the regressors read FBG alone (said in
  # reports/align.json); live, the runner takes the motor state beside the FBG packets
  actuation: true
  actuation_signals: [cable_residual]  # position, tension, bend (commanded, rad), tension_balance (diff, sum), cable_residual (the bending the cables do not explain; fitted on the offline free sweeps)
  actuation_tolerance_s: 0.005  # a sample with no motor state this close before it has none
  actuation_for: regressors     # all (the detector and the regressors; a sample without a motor state is dropped), or regressors (location and force only; the detector keeps every sample)
  actuation_lever_arm_mm: 2.5   # the cables' lever arm, for bend
  # cable_residual's map from [1, T_1 - T_2, T_1 + T_2, u_1 - u_2]: linear, or tension_cubic
  # (and (T_1 - T_2)^3: 8 ppm left in a held-out free sweep against 13-22, and the
  # location lower out of fold in every fold, 1.45 -> 1.05 mm; docs/labels.md)
  cable_map: tension_cubic
reference_window_s: 0.5   # that start: the CM straight and free (the rig moves from ~0.8 s)
