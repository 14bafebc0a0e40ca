# @package _global_
# A tiny dataset for smoke tests and trying things out.
sim:
  placements: 2
