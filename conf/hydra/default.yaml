# Run and sweep dirs carry microseconds so same-second launches never collide. The sweep dir does not use
# task_name: experiments set their own, and one sweep's jobs must share one folder.
run:
  dir: ${paths.log_dir}/${task_name}/runs/${now:%Y-%m-%d_%H-%M-%S_%f}
sweep:
  dir: ${paths.log_dir}/multiruns/${now:%Y-%m-%d_%H-%M-%S_%f}
  subdir: ${hydra.job.num}
job:
  chdir: false
job_logging:
  root:
    level: INFO
