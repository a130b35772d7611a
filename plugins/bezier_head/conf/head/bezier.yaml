# Bezier Head (plugin `bezier_head`): an MLP regresses n_ctrl control points of one degree-(n_ctrl - 1) Bezier
# curve, decoded at t / (T - 1) with the Bernstein basis; supervised by the dynamic-aware loss (`loss` group).
_target_: bezier_head.BezierHead
horizon: ${horizon}
context_dim: ${front_end.context_dim}
hidden_dim: ${size.hidden_dim}
n_ctrl: 6
layers: 2
dropout: 0.0
