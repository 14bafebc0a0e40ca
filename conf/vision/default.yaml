threshold: 100
erode_px: 3
dilate_px: 3
