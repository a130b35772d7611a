# The expert's local target (+ Gaussian noise, metres std) and a plain observation encoding: trains heads alone.
_target_: dynfly.front_ends.oracle.OracleFrontEnd
context_dim: ${size.context_dim}
hidden_dim: 64
channels: 16
semantic_dim: 4
vocab: 1024
history: ${data.history}
target_noise: 0.0
context_tokens: false
detach_target: true
freeze: false
checkpoint: null
