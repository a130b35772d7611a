# @package _global_
# No Dyn (lambda_v = lambda_a = lambda_h = 0), over the LongFly-style front-end.
defaults:
  - override /front_end: longfly
  - override /head: spline_dit
  - override /loss: no_dyn

task_name: no_dyn
