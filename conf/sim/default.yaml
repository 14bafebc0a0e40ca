# The rig simulator (stage `simulate`). Units are in the key names; every key
# is documented in src/contactguard/rig/config.py and docs/rig.md.
#   dvc exp run -S sim.placements=8
#   dvc exp run -S sim.fbg.fibre_angles_deg='[0,90,180,270]'   (4 fibres, 12 channels)
seed: 7
placements: 5
offline_material: abs
offline_duration_s: 114.0
# offline sessions with a stylus pressing the held CM from either side (0: the paper's protocol)
offline_probe_sessions: 3
# offline sessions of free sweeps, obstacle removed, over the whole bend range on
# both sides (0: the paper's protocol); reports/coverage.md shows what they add
offline_free_sessions: 2
offline_free_duration_s: 90.0
# new places and seeds for every kind: about 170 contact events (>= 37 a kind)
# and 23.6 minutes of free motion by the simulator's ground truth (docs/rig.md)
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
  fibre_angles_deg: [0.0, 120.0, 240.0]
  node_positions_mm: [8.0, 17.5, 27.0]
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
  base_px: [160.0, 210.0]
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
  speed_deg_s: [10.0, 60.0]
  pause_s: [0.0, 1.5]
  overdrive_deg: [3.0, 25.0]
  p_hit: 0.6
  p_near_miss: 0.2
  far_side_deg: [20.0, 75.0]
  max_bend_deg: 95.0
