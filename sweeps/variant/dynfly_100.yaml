# @package _global_
# DynFly trained on all training episodes.
data:
  fraction: 1.0
