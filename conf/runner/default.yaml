# The online runner (contactguard run / sonify / demo); see docs/online.md.
# models:/<name>@<alias>, models:/<name>/<version>, or a models/<library> folder
model_uri: models:/contactguard-collision@champion
# auto: the fastest predictor that reproduces ONNX Runtime within 1e-6
predictor: auto
# a sensor silent longer than this is reported lost (/sensor 0)
sensor_timeout_s: 0.05
heartbeat_hz: 10.0
status_repeat_s: 1.0
demo_dir: reports/demo
stream:
  kind: udp            # udp | osc | replay | lsl
  host: 127.0.0.1
  port: 9000
  channel_names: [f0_n0, f0_n1, f0_n2, f1_n0, f1_n1, f1_n2, f2_n0, f2_n1, f2_n2]
  allow_from: []       # sender IPs accepted; empty: any
  osc_address: /contactguard/fbg
  # a model with actuation inputs (align.features.actuation): the motor state,
  # every position (m) then every tension (N) in this order, as CGMO packets
  # (udp) or OSC messages to osc_motor_address (docs/online.md)
  motor_names: [left, right]
  osc_motor_address: /contactguard/motors
  replay_path: null
  replay_speed: 1.0    # 0: as fast as possible
  lsl_name: contactguard-fbg
  # device time stepping back, or ahead of the runner's clock by more: a clock jump (new segment)
  max_clock_jump_s: 2.0
  # live sources: poll without blocking for up to this long before blocking (0: block);
  # keeps the core and caches warm between samples at the cost of that core (docs/online.md)
  busy_poll_s: 0.0
  # live sources, after a motor state: poll for up to this long for the FBG sample
  # that follows it, instead of sleeping the few microseconds between them (0: block)
  motor_poll_s: 0.0005
osc:
  host: 127.0.0.1
  port: 9001
  prefix: /contactguard
# used only when the model carries no thresholds of its own
thresholds:
  "on": 0.6
  "off": 0.4
  min_hold_s: 0.25
# samples outside the training data's wavelength range (+- margin) are dropped;
# this many in a row report the sensor faulty (/sensor 2)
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
  pan_length_mm: 35.0   # a model with a location regressor: the alarm pans from the base (left) to the tip (right)
