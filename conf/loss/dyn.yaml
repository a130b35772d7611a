# The paper's dynamic-aware loss ("Base Dyn"): weights of flow matching, position, finite-difference velocity
# and acceleration, heading and target anchor; alpha weighs the squared-acceleration penalty inside `acc`.
# vel_max / acc_max: optional hinge upper bounds on |v| (m/step) and |a| (m/step^2), weighted by vel_bound / acc_bound.
_target_: dynfly.motion.losses.DynamicAwareLoss
fm: 1.0
pos: 1.0
vel: 0.2
acc: 0.05
head: 0.05
tar: 0.1
alpha: 0.1
eps: 1.0e-6
vel_max: null
acc_max: null
vel_bound: 0.0
acc_bound: 0.0
beta: 1.0
