# AdamW, the paper's learning rate.
_target_: torch.optim.AdamW
_partial_: true
lr: 5.0e-4
weight_decay: 1.0e-4
betas: [0.9, 0.999]
