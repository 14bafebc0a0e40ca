# Vision labels (the `label` stage); docs/labels.md explains every key.
# Geometry and grey levels match the simulator's camera (docs/rig.md):
# 320x240, 3 px/mm, CM 6 mm = 18 px wide, base at (160, 210) on a 48 px
# wide dark mount, background ~205 at the centre falling to ~140 in the
# corners, objects 50..100.
foreground: dark          # objects are darker than the background
threshold: 120            # grey level between objects and background
erode_px: 3               # paper: erosion, then dilation, small kernels
dilate_px: 3
connectivity: 8
gap_ridge_px: 3           # cut bright gap ridges at most 2 px wide (0: off); the CM highlight (4-5 px) survives
gap_ridge_grey: 10        # ... rising this far above their dark sides (smoothed: noise sigma ~0.8; a point contact's saddle rises ~7-9) ...
gap_ridge_min_grey: 0     # ... on pixels brighter than this (a sub-pixel gap peaks below 85: keep 0)
gap_smooth_sigma_px: 0.7  # the ridge test runs on the grey image smoothed by this Gaussian (0: unsmoothed)
base_px: [160.0, 210.0]   # where the CM leaves its mount (pixel x, y)
base_search_px: 6
min_cm_area_px: 300       # the CM alone is ~1,900 px
min_obstacle_area_px: 200
obstacle_min_width_px: 22 # wider than the CM (18 px), narrower than any obstacle (>= 27 px): no 22 px disc fits in the CM
min_core_area_px: 4
base_exclusion_px: 30     # the mount's own core lies within ~22 px of the base
contact_band_px: 2
px_per_mm: 3.0            # the camera's scale (calibrate on a ruler): contact location in mm
cm_length_mm: 35.0        # the CM's length from the base: arc lengths are clipped to it
centreline_band_px: 5     # the CM's centreline: one centroid per 5 px of the wavefront from the base
skip_undecodable: false
figure_frames: 4
workers: 2                # the label stage's processes, one core each; the labels do not depend on it
