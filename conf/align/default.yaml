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
features:                 # per-sample features (dataset.features)
  raw: true               # the paper's 9 wavelengths, nm
  differential: false     # per channel, common-mode-free strain, ppm
  bending: false          # per node, bending vector x/y, ppm
  fibre_angles_deg: []    # empty: evenly spaced
