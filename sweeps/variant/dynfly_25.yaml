# @package _global_
# DynFly trained on 25% of the training episodes (the paper's low-data block).
data:
  fraction: 0.25
