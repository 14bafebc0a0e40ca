# Recordings written by the built-in rig simulator (the `simulate` stage).
kind: sim
path: data/raw/sim
strict: false
topics:
  fbg: /cm/fbg/wavelengths
  camera: /camera/overhead/image/compressed
  motors: /cm/motors/state
  ground_truth: /sim/ground_truth
