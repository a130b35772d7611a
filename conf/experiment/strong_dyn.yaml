# @package _global_
# Strong Dyn (lambda_v 0.4, lambda_a 0.1, lambda_h 0.1), over the LongFly-style front-end.
defaults:
  - override /front_end: longfly
  - override /head: spline_dit
  - override /loss: strong_dyn

task_name: strong_dyn
