# The expert's local target (+ Gaussian noise, metres std) and a plain observation encoding: trains heads alone.
_target_: dynfly.front_ends.oracle.OracleFrontEnd
context_dim: ${size.context_dim}
hidden_dim: 64
channels: 16
semantic_dim: 4
vocab: 1024
history: ${data.history}
target_noise: 0.0
odometry_scale: 100.0     # metres: odometry positions are divided by this in the goal encoder
odometry_bands: 2         # Fourier bands of the odometry position (wavelengths 2, 4, ... x odometry_scale)
context_tokens: false
detach_target: true
freeze: false
checkpoint: null
