# Primary config of `python -m dynfly.train`. Pick a paper variant with `+experiment=NAME`
# (experiment is deliberately not in this defaults list), a size with `scale=cpu|paper`, a smoke run with `debug=fast`.
defaults:
  - data: embedded
  - front_end: oracle
  - head: spline_dit
  - loss: dyn
  - optim: adamw
  - scheduler: none
  - trainer: default
  - logger: csv
  - callbacks: default
  - paths: default
  - hydra: default
  - rollout: default
  - scale: cpu
  - _self_
  - debug: null
  # a debug setting's data-specific part (debug_data/<debug>_<data>.yaml, e.g. the tiny embedded world)
  - optional debug_data: ${debug}_${data}

task_name: train
seed: 0
# T: waypoints per prediction (1 m apart). Data and heads read it from here.
horizon: 7
# Optional path of a checkpoint to resume training from (restores weights, optimizer and step count).
ckpt_path: null
# What flies in the closed loop: `model` (the trained front-end + head) or `expert` (the reference path,
# the tables' Human row; no training).
policy: model
# Run the closed-loop test of the final checkpoint after training (needs a source with a world).
closed_loop: true
# The sampler's inference fast paths, read by the heads that have them (the Spline-DiT); `head.inference_dtype`,
# `head.cuda_graph` and `head.torch_compile` set the same for one head. dtype: float32 | bfloat16 (a bf16 weight
# copy for generate); cuda_graph: replay the whole sampler as one CUDA graph on CUDA inputs; torch_compile: the
# sampler loop under torch.compile (the first call per batch shape compiles; slower than eager on CPUs).
inference:
  dtype: float32
  cuda_graph: false
  torch_compile: false
