# @package _global_
# The paper's sizes and schedule (Spline-DiT 512 / 6 blocks / 8 heads, batch 8 x 8 GPUs, lr 5e-4, 6 epochs, bf16).
size:
  hidden_dim: 512
  depth: 6
  heads: 8
  context_dim: 256
data:
  batch_size: 64
trainer:
  max_epochs: 6
  precision: bf16-mixed
