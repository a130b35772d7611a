# @package _global_
# The Bezier head (this plugin) with the Base Dyn loss over the LongFly-style front-end:
# `python -m dynfly.train +experiment=bezier_dyn`.
defaults:
  - override /front_end: longfly
  - override /head: bezier
  - override /loss: dyn

task_name: bezier_dyn
