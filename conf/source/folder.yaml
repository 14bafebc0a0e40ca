# A lab's own recordings: MCAP files and/or CSV session folders under `path`.
#   dvc exp run -S source=folder -S source.path=/data/my-rig
kind: folder
path: data/raw/lab
strict: false
topics:
  fbg: /cm/fbg/wavelengths
  camera: /camera/overhead/image/compressed
  motors: /cm/motors/state
  ground_truth: /sim/ground_truth
