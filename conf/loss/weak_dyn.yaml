# Weak Dyn: half the Base dynamic weights.
defaults:
  - dyn
  - _self_

vel: 0.1
acc: 0.025
head: 0.025
