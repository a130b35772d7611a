# @package _global_
# "Fixed Action": straight ahead every step; the head has no parameters, so nothing is trained.
defaults:
  - override /head: fixed
