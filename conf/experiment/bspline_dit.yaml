# @package _global_
# B-spline DiT (Spline-DiT flow matching, no dynamic-aware loss), over the LongFly-style front-end.
defaults:
  - override /front_end: longfly
  - override /head: spline_dit
  - override /loss: no_dyn

task_name: bspline_dit
