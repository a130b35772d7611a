# No Dyn: position, target and flow matching only; vel/acc/head are still logged.
defaults:
  - dyn
  - _self_

vel: 0.0
acc: 0.0
head: 0.0
