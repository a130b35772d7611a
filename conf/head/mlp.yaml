# The "MLP Head": TravelUAV-style trajectory completion, an MLP regresses the T waypoints directly.
_target_: dynfly.heads.MLPHead
horizon: ${horizon}
context_dim: ${front_end.context_dim}
hidden_dim: ${size.hidden_dim}
layers: 2
dropout: 0.0
