# Generated from conf/ by 'contactguard config compose'. Edit conf/, not this file.
seed: 42
mlflow:
  tracking_uri: sqlite:///mlflow.db
  experiment: contactguard
  registered_model: contactguard-collision
source:
  kind: sim
  path: data/raw/sim
  strict: false
  topics:
    fbg: /cm/fbg/wavelengths
    camera: /camera/overhead/image/compressed
    motors: /cm/motors/state
    ground_truth: /sim/ground_truth
    force: /sim/ground_truth
  manifest: manifest.csv
  channel_names:
  - f0_n0
  - f0_n1
  - f0_n2
  - f1_n0
  - f1_n1
  - f1_n2
  - f2_n0
  - f2_n1
  - f2_n2
  fill_nan_max_samples: 5
  verify_images: false
sim:
  seed: 7
  placements: 5
  offline_material: abs
  offline_duration_s: 114.0
  offline_probe_sessions: 3
  offline_free_sessions: 2
  offline_free_duration_s: 90.0
  unseen:
  - material: gelatin
    count: 10
    duration_s: 60.0
  - material: foam
    count: 8
    duration_s: 60.0
  - material: abs
    count: 12
    duration_s: 40.0
  - material: hand
    count: 5
    duration_s: 60.0
  workers: 2
  rod:
    n_joints: 40
    length_mm: 35.0
    outer_diameter_mm: 6.0
    inner_diameter_mm: 4.0
    ei_n_m2: 0.0015
    distal_stiffening: 0.5
    stiffness_spread: 0.03
    rest_angle_spread_deg: 0.05
  cables:
    lever_arm_mm: 2.5
    stiffness_n_per_m: 20000.0
    pretension_n: 5.0
    max_tension_n: 40.0
    capstan_mu: 0.1
    tension_noise_n: 0.05
  solver:
    tol_rad: 1.0e-07
    max_iter: 50
  materials:
    abs:
      stiffness_n_per_m: 100000.0
      viscous_stiffness_n_per_m: 0.0
      relax_time_s: 1.0
      albedo: 0.25
      warms: false
    gelatin:
      stiffness_n_per_m: 300.0
      viscous_stiffness_n_per_m: 0.0
      relax_time_s: 1.0
      albedo: 0.4
      warms: false
    foam:
      stiffness_n_per_m: 150.0
      viscous_stiffness_n_per_m: 400.0
      relax_time_s: 0.8
      albedo: 0.33
      warms: false
    hand:
      stiffness_n_per_m: 1500.0
      viscous_stiffness_n_per_m: 0.0
      relax_time_s: 1.0
      albedo: 0.3
      warms: true
  fbg:
    rate_hz: 100.0
    fibre_angles_deg:
    - 0.0
    - 120.0
    - 240.0
    node_positions_mm:
    - 8.0
    - 17.5
    - 27.0
    core_offset_mm: 0.1
    grating_length_mm: 3.0
    bend_plane_deg: 0.0
    twist_spread_deg: 2.0
    base_wavelength_nm: 1535.0
    grating_spacing_nm: 12.0
    base_spread_nm: 0.2
    window_half_width_nm: 6.0
    photoelastic: 0.22
    fibre_cte_per_k: 5.5e-07
    thermo_optic_per_k: 6.7e-06
    substrate_cte_per_k: 1.1e-05
    axial_stiffness_n: 785000.0
    gain_mismatch_min: 0.01
    gain_mismatch_max: 0.03
    noise_pm: 1.0
    random_loss_prob: 0.0001
    ambient_offset_k: 1.0
    drift_k_per_min_min: 0.1
    drift_k_per_min_max: 1.0
    drift_wobble_k: 0.05
    hand_warming_k: 2.0
    warm_time_s: 4.0
    cool_time_s: 10.0
    warm_width_mm: 6.0
  camera:
    rate_hz: 30.0
    width_px: 320
    height_px: 240
    px_per_mm: 3.0
    base_px:
    - 160.0
    - 210.0
    mount_width_mm: 16.0
    encoding: jpeg
    jpeg_quality: 85
    illumination: 205.0
    vignetting: 0.25
    gradient_grey: 15.0
    gain_jitter: 0.01
    blur_sigma_px: 1.0
    noise_grey: 2.0
    cm_albedo: 0.27
    cm_highlight_albedo: 0.38
    mount_albedo: 0.22
    latency_ms: 45.0
    latency_spread_ms: 10.0
    drift_ppm: 40.0
    drift_spread_ppm: 15.0
    frame_drop_prob: 0.002
  drive:
    speed_deg_s:
    - 10.0
    - 60.0
    pause_s:
    - 0.0
    - 1.5
    overdrive_deg:
    - 3.0
    - 25.0
    p_hit: 0.6
    p_near_miss: 0.2
    far_side_deg:
    - 20.0
    - 75.0
    max_bend_deg: 95.0
vision:
  foreground: dark
  threshold: 120
  erode_px: 3
  dilate_px: 3
  connectivity: 8
  gap_ridge_px: 3
  gap_ridge_grey: 10
  gap_ridge_min_grey: 0
  gap_smooth_sigma_px: 0.7
  base_px:
  - 160.0
  - 210.0
  base_search_px: 6
  min_cm_area_px: 300
  min_obstacle_area_px: 200
  obstacle_min_width_px: 22
  min_core_area_px: 4
  base_exclusion_px: 30
  contact_band_px: 2
  px_per_mm: 3.0
  cm_length_mm: 35.0
  centreline_band_px: 5
  skip_undecodable: false
  figure_frames: 4
  workers: 2
align:
  tolerance_s: 0.05
  direction: nearest
  offset:
    estimate: true
    max_lag_s: 0.5
    coarse_step_s: 0.005
    fine_step_s: 0.0005
    poly_degree: 3
    min_correlation: 0.8
    drift: true
    drift_windows: 4
    drift_search_s: 0.05
    max_drift_ppm: 1000.0
    fixed_offset_s: 0.0
  features:
    raw: false
    differential: false
    bending: false
    shape: true
    shape_eps_ppm: 300.0
    fibre_angles_deg: []
    reference_wavelength_nm: null
    temporal:
      lags_ms:
      - 20
      - 50
      - 100
      - 250
      of: shape
      max_gap_ms: null
    actuation: true
    actuation_signals:
    - cable_residual
    actuation_tolerance_s: 0.005
    actuation_for: regressors
    actuation_lever_arm_mm: 2.5
    cable_map: tension_cubic
  reference_window_s: 0.5
cv:
  k: 4
  shuffle: true
  select_by: grouped
  group_folds: 0
model:
  libraries:
  - sklearn_gbm
  - sklearn_hist
  - xgboost
  - lightgbm
  n_threads: 1
  oof_max_rows: null
  threshold_prefer_on: 0.6
  threshold_j_tolerance: 0.01
  threshold_gap: 0.2
  threshold_rule: events
  threshold_max_false_alarms_per_min: 0.5
  regression:
    enabled: true
    n_estimators:
    - 150
    max_depth:
    - 3
    - 5
    learning_rate:
    - 0.2
    max_rows: 4000
    fit_max_rows: 10000
    group_folds: 3
    select_by: mean_abs
    select_rule: one_se
    transfer_check: kinds
    force_transform: sqrt
    location_baseline: residual_profile
    baseline_degree: 3
    baseline_alpha: 1.0
    baseline_weight: sqrt_magnitude
    force_baseline: residual_magnitude
    force_baseline_degree: 2
    location_clip: labels
tune:
  backend: local
  dask_address: ''
  dask_workers: 2
  local_workers: 2
  max_rows: 4000
  stage1:
    n_estimators:
    - 50
    - 100
    max_depth:
    - 3
    - 5
    learning_rate: 0.1
    max_features: all
    subsample: 1.0
  stage2:
    learning_rate:
    - 0.2
    - 0.6
    - 1.0
    max_features:
    - all
    - log2
    subsample:
    - 1.0
    - 0.2
  curves:
    enabled: true
    learning_rates:
    - 1.0
    - 0.8
    - 0.6
    - 0.4
    - 0.2
    subsamples:
    - 1.0
    - 0.2
    n_estimators: null
evaluate:
  gates:
    min_balanced_accuracy: 0.9
    max_false_alarms_per_min: 1.0
    max_missed_share: 0.02
    max_latency_p95_ms: 150.0
    min_kind_balanced_accuracy: 0.9
  cv_gates: true
  rank_by:
  - latency_p95_ms
  - cv
  events:
    merge_gap_s: 0.2
    min_duration_s: 0.1
    match_tolerance_s: 0.5
  intervals:
    n_resamples: 2000
    seed: 0
  location:
    cm_length_mm: 35.0
    force_min_n: 0.2
    bin_mm: 2.5
    force_bins_n:
    - 0.0
    - 0.05
    - 0.1
    - 0.2
    - 0.5
    - 1.0
    - 2.0
  sample_threshold: 0.5
  roc_points: 200
  promote: auto
runner:
  model_uri: models:/contactguard-collision@champion
  predictor: auto
  sensor_timeout_s: 0.05
  heartbeat_hz: 10.0
  status_repeat_s: 1.0
  demo_dir: reports/demo
  stream:
    kind: udp
    host: 127.0.0.1
    port: 9000
    channel_names:
    - f0_n0
    - f0_n1
    - f0_n2
    - f1_n0
    - f1_n1
    - f1_n2
    - f2_n0
    - f2_n1
    - f2_n2
    allow_from: []
    osc_address: /contactguard/fbg
    motor_names:
    - left
    - right
    osc_motor_address: /contactguard/motors
    replay_path: null
    replay_speed: 1.0
    lsl_name: contactguard-fbg
    max_clock_jump_s: 2.0
    busy_poll_s: 0.0
    motor_poll_s: 0.0005
  osc:
    host: 127.0.0.1
    port: 9001
    prefix: /contactguard
  thresholds:
    'on': 0.6
    'off': 0.4
    min_hold_s: 0.25
  plausibility:
    margin_nm: 2.0
    fault_after_samples: 10
  sound:
    sample_rate_hz: 22050
    silent_below: 0.3
    tone_low_hz: 440.0
    tone_high_hz: 880.0
    pulse_low_hz: 2.0
    pulse_high_hz: 10.0
    gain: 0.3
    pan_length_mm: 35.0
