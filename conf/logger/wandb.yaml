# Offline unless WANDB_MODE says otherwise (WANDB_MODE=disabled writes nothing).
wandb:
  _target_: lightning.pytorch.loggers.WandbLogger
  project: dynfly
  name: ${task_name}
  save_dir: ${paths.output_dir}
  offline: ${oc.env:DYNFLY_WANDB_OFFLINE,true}
  log_model: false
  tags: []
