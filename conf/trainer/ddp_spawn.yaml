# Several processes on one machine without a launcher (CPU: gloo). Used by the CPU DDP test.
defaults:
  - default
accelerator: cpu
strategy: ddp_spawn
devices: 2
