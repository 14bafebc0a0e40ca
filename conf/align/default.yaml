tolerance_s: 0.05
