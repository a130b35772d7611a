# Offline unless WANDB_MODE says otherwise (online; disabled writes nothing), as wandb itself reads it.
wandb:
  _target_: lightning.pytorch.loggers.WandbLogger
  project: dynfly
  name: ${task_name}
  save_dir: ${paths.output_dir}
  mode: ${oc.env:WANDB_MODE,offline}
  log_model: false
  tags: []
