# @package _global_
# Smoke setting: any experiment end to end (tiny data, a few steps, a tiny closed loop) in well under a minute.
# The data option's own smoke settings come from debug_data/fast_<data option>.yaml when there is one.
size:
  hidden_dim: 32
  depth: 1
  heads: 2
  context_dim: 32
trainer:
  max_epochs: 1
  limit_val_batches: 2
  log_every_n_steps: 1
  enable_progress_bar: false
callbacks:
  progress: null
data:
  batch_size: 16
  max_train_samples: 96
  max_val_samples: 32
eval:
  max_episodes: 3
  max_steps: 12
  plot_episodes: 2
