# @package _global_
# B-spline Head (deterministic control-point regression, no dynamic-aware loss), over the LongFly-style front-end.
defaults:
  - override /front_end: longfly
  - override /head: bspline
  - override /loss: no_dyn

task_name: bspline_head
