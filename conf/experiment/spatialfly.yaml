# @package _global_
# SpatialFly with its own TravelUAV-style MLP head (no dynamic-aware terms): the baseline row of the compatibility
# table. Same front-end and training settings as spatialfly_dyn.
defaults:
  - override /front_end: spatialfly
  - override /head: mlp
  - override /loss: no_dyn

task_name: spatialfly
