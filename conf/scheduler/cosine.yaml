# Cosine decay over the whole run, stepped every optimizer step (T_max is set from the trainer's step count).
_target_: torch.optim.lr_scheduler.CosineAnnealingLR
_partial_: true
T_max: null
eta_min: 1.0e-6
interval: step
