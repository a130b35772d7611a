# The "B-spline Head": an MLP regresses control points, decoded by the clamped B-spline basis.
_target_: dynfly.heads.BSplineHead
horizon: ${horizon}
context_dim: ${front_end.context_dim}
n_ctrl: 8
degree: auto
hidden_dim: ${size.hidden_dim}
layers: 2
dropout: 0.0
