# TravelUAV's StepLR(5, 0.1), stepped per epoch.
_target_: torch.optim.lr_scheduler.StepLR
_partial_: true
step_size: 5
gamma: 0.1
interval: epoch
