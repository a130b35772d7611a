# @package _global_
# Smoke setting: any experiment end to end (tiny data, a few steps, a tiny closed loop) in well under a minute.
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
  source:
    n_maps: 3
    unseen_maps: 1
    map_size: 200.0
    path_length: [40.0, 160.0]
    episodes: {train: 6, val: 2, test_seen: 3, unseen_map: 3, unseen_object: 3}
    progress: false
  batch_size: 16
  max_train_samples: 96
  max_val_samples: 32
eval:
  max_episodes: 3
  max_steps: 12
  plot_episodes: 2
