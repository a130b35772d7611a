# @package _global_
# "Random Action": random horizontal steps; the head has no parameters, so nothing is trained.
defaults:
  - override /head: random
