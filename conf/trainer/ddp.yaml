# Lightning DDP over GPUs and nodes. On SLURM launch one task per GPU with the submitit presets
# (hydra/launcher=slurm_ddp: tasks_per_node == gpus_per_node == trainer.devices, nodes == trainer.num_nodes).
defaults:
  - default
accelerator: gpu
strategy: ddp
devices: 4
num_nodes: 1
sync_batchnorm: true
use_distributed_sampler: true
precision: bf16-mixed
