# @package hydra.launcher
# SLURM through submitit, one job per sweep job with one GPU each (needs `pip install hydra-submitit-launcher`).
#   python -m dynfly.train -cd sweeps -cn components hydra/launcher=slurm_gpu trainer=gpu \
#     hydra.launcher.partition=PARTITION [hydra.launcher.timeout_min=...]
# Keys are the plugin's SlurmQueueConf (hydra_plugins.hydra_submitit_launcher.config).
defaults:
  - submitit_slurm

_target_: hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
name: ${hydra.job.name}
partition: null
timeout_min: 720
nodes: 1
tasks_per_node: 1
gpus_per_node: 1
cpus_per_task: 8
mem_gb: 64
signal_delay_s: 120
max_num_timeout: 0
array_parallelism: 64
additional_parameters: {}
setup: null
