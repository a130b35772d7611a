# @package _global_
# SpatialFly + the DynFly motion layer (Spline-DiT, dynamic-aware loss): only the trajectory module changes.
defaults:
  - override /front_end: spatialfly
  - override /head: spline_dit
  - override /loss: dyn

task_name: spatialfly_dyn
