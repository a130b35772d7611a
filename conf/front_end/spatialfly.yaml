# SpatialFly-style geometry-guided front-end: depth lifted to body-frame points -> geometry tokens, semantic tokens
# aligned to them by gated cross-attention, + instruction.
_target_: dynfly.front_ends.spatialfly.SpatialFlyFrontEnd
context_dim: ${size.context_dim}
hidden_dim: 64            # token width inside the front-end
tokens: 4                 # context tokens M
grid: 4                   # G x G patches per view -> 5 G^2 geometry / semantic tokens
heads: 4
semantic_dim: 4
point_dim: 32
channels: 32
vocab: 1024
instruction_layers: 0
gate_init: 0.01
point_scale: 20.0         # metres per unit of the point encoder's input
depth_kind: planar        # planar (along the optical axis) | perspective (along the ray)
odometry_scale: 100.0     # metres: odometry positions are divided by this in the goal encoder
odometry_bands: 2         # Fourier bands of the odometry position (wavelengths 2, 4, ... x odometry_scale)
context_tokens: false
intent_weight: 1.0
intent_loss: traveluav
detach_target: true
freeze: false
checkpoint: null
