# "Fixed Action": straight ahead at `spacing` metres per waypoint; no parameters, not trained.
_target_: dynfly.heads.FixedHead
horizon: ${horizon}
context_dim: ${front_end.context_dim}
spacing: 1.0
