# @package _global_
# MLP Head (TravelUAV-style trajectory-completion MLP, no dynamic-aware loss), over the LongFly-style front-end.
defaults:
  - override /front_end: longfly
  - override /head: mlp
  - override /loss: no_dyn

task_name: mlp_head
