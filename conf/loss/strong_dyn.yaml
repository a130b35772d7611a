# Strong Dyn: twice the Base dynamic weights.
defaults:
  - dyn
  - _self_

vel: 0.4
acc: 0.1
head: 0.1
