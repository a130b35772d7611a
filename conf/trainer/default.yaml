_target_: lightning.pytorch.Trainer
accelerator: auto
devices: 1
num_nodes: 1
precision: 32-true          # bf16-mixed on hardware that supports it (scale=paper selects it)
max_epochs: 8
max_steps: -1
gradient_clip_val: 1.0
gradient_clip_algorithm: norm
log_every_n_steps: 10
check_val_every_n_epoch: 1
deterministic: false
default_root_dir: ${paths.output_dir}
enable_model_summary: false
