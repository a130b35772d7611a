# "Random Action": horizontal steps of `spacing` metres in random directions; no parameters, not trained.
_target_: dynfly.heads.RandomHead
horizon: ${horizon}
context_dim: ${front_end.context_dim}
spacing: 1.0
seed: null            # null: the global torch RNG (seeded by the run); an int: a private generator
