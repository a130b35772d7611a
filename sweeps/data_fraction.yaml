# Reproduces the paper's Test Seen table (Table tab:seen_results): DynFly trained on 25% and 100% of the training
# episodes, beside the reference rows Fixed Action, Random Action (heads without training) and the expert flying
# the reference path (the table's Human row: policy=expert, no training). 3 seeds.
#   python -m dynfly.train -cd sweeps -cn data_fraction         [debug=fast | scale=paper] [hydra/launcher=joblib]
# Each row is one option of the `variant` group next to this file (sweeps/variant/*.yaml).
defaults:
  - train
  - experiment: base_dyn
  - _self_

hydra:
  searchpath:
    - pkg://dynfly.conf
  mode: MULTIRUN
  sweep:
    dir: ${paths.log_dir}/sweeps/data_fraction/${now:%Y-%m-%d_%H-%M-%S_%f}
    subdir: ${hydra.job.num}
  sweeper:
    params:
      +variant: dynfly_25,dynfly_100,fixed_action,random_action,expert
      seed: 0,1,2
  callbacks:
    aggregate:
      _target_: dynfly.aggregate.AggregateCallback
      sweep_dir: null

dynfly_table:
  name: data_fraction
  rows:
    DynFly (25% Training Data): {+variant: dynfly_25}
    DynFly (100% Training Data): {+variant: dynfly_100}
    Fixed Action: {+variant: fixed_action}
    Random Action: {+variant: random_action}
    Expert (reference path): {+variant: expert}
  tables:
    - key: data_fraction
      title: Results on the Test Seen set (25% and 100% training data)
      paper: seen
      splits: [test_seen]
      metrics: [NE, SR, OSR, SPL]
