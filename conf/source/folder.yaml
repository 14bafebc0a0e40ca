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
  force: /sim/ground_truth   # force_n labels (N) for the force model; null: none, no force model
# manifest.csv at the root of `path` supplies or overrides role/material/placement_id
manifest: manifest.csv
# names of the FBG values when a recording does not name them (ROS 2 Float64MultiArray)
channel_names: [f0_n0, f0_n1, f0_n2, f1_n0, f1_n1, f1_n2, f2_n0, f2_n1, f2_n2]
# runs of at most this many lost peaks (NaN) hold the last valid value; longer stay NaN
fill_nan_max_samples: 5
# every image is checked for damage (PNG CRCs, JPEG end marker); true also decodes each
# one (1 to 4 ms a frame) to drop the few that pass the check but do not decode
verify_images: false
