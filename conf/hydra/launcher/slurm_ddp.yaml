# @package hydra.launcher
# SLURM through submitit, each sweep job a multi-node Lightning DDP run: one task per GPU, so
# tasks_per_node == gpus_per_node == trainer.devices and nodes == trainer.num_nodes (Lightning reads the
# SLURM environment of every task). Needs `pip install hydra-submitit-launcher`.
#   python -m dynfly.train -cd sweeps -cn components hydra/launcher=slurm_ddp trainer=ddp \
#     trainer.devices=8 trainer.num_nodes=2 hydra.launcher.partition=PARTITION
defaults:
  - submitit_slurm

_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
name: ${hydra.job.name}
partition: null
timeout_min: 1440
nodes: ${trainer.num_nodes}
tasks_per_node: ${trainer.devices}
gpus_per_node: ${trainer.devices}
cpus_per_task: 8
mem_gb: 256
signal_delay_s: 120
max_num_timeout: 0
array_parallelism: 16
additional_parameters: {}
setup: null
