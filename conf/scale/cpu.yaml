# @package _global_
# The embedded default on a 2-core CPU: a small Spline-DiT and front-end, a short schedule.
# `size` is read by the heads and front-ends (hidden_dim, depth, heads, context_dim).
# `make train` (python -m dynfly.train +experiment=base_dyn) takes about 5 minutes with these (budget: 10).
size:
  hidden_dim: 128
  depth: 3
  heads: 4
  context_dim: 128
data:
  batch_size: 64
trainer:
  max_epochs: 16
