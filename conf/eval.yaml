# Primary config of `python -m dynfly.evaluate ckpt_path=...`: the closed-loop test of any dynfly checkpoint.
# The model and its data source are rebuilt from the config stored inside the checkpoint; `data` here overrides it.
defaults:
  - rollout: default
  - paths: default
  - hydra: default
  - _self_

task_name: evaluate
seed: 0
ckpt_path: ???
policy: model
data: null
# The sampler's inference fast paths for this evaluation (null: as the checkpoint's run had them), e.g.
# `inference.dtype=bfloat16` or, on CUDA, `inference.cuda_graph=true`; see train.yaml.
inference:
  dtype: null
  cuda_graph: null
  torch_compile: null
# The closed-loop settings (`eval.*`) are rollout/default.yaml's, not the ones the checkpoint's training run flew
# its test with (a debug=fast run: eval.max_steps=12); each one that differs is logged, and metrics.json records them.
