# @package eval
# Closed-loop evaluation settings (dynfly.sim rollout + dynfly.metrics), shared by train.yaml and eval.yaml.
splits: [test_seen, unseen_map, unseen_object]
max_episodes: null       # per split; null = all
batch_size: 256          # episodes rolled out in lockstep
max_steps: 200           # model steps per episode
execute: 5               # waypoints flown per model step before re-planning
stop_distance: 18.0      # the detector fires when the target is visible closer than this (m)
success_radius: 20.0     # SR / OSR radius (m, 3-D)
ndtw_eta: 3.0            # NDTW normaliser (paper: 3.0; AerialVLN: 20)
steps: null              # sampler steps at evaluation (null: the head's default)
plot_episodes: 4         # episodes drawn in the top-down and 3-D plots
device: auto             # where the policy runs: auto (CUDA when available, else the CPU), cpu, cuda, cuda:N
