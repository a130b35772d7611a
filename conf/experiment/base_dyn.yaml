# @package _global_
# DynFly Full (Spline-DiT + dynamic-aware loss, Base Dyn weights), over the LongFly-style front-end.
defaults:
  - override /front_end: longfly
  - override /head: spline_dit
  - override /loss: dyn

task_name: base_dyn
