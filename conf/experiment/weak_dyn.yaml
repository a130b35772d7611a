# @package _global_
# Weak Dyn (lambda_v 0.1, lambda_a 0.025, lambda_h 0.025), over the LongFly-style front-end.
defaults:
  - override /front_end: longfly
  - override /head: spline_dit
  - override /loss: weak_dyn

task_name: weak_dyn
