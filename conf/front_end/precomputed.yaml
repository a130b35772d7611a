# Context and target read from the batch (data=features); no encoder. context_dim must equal the features' D.
_target_: dynfly.front_ends.precomputed.PrecomputedFrontEnd
context_dim: ${size.context_dim}
detach_target: true
freeze: false
