# Reproduces the paper's component ablation (Table tab:component_ablation, Test Unseen, Full/Easy/Hard):
# MLP Head -> B-spline Head -> B-spline DiT -> DynFly Full (B-spline + Spline-DiT + dynamic-aware loss), 3 seeds.
#   python -m dynfly.train -cd sweeps -cn components            [debug=fast | scale=paper] [hydra/launcher=joblib]
# Ends with the table printed; re-aggregate with `python -m dynfly.aggregate SWEEP_DIR`.
defaults:
  - train
  - _self_

hydra:
  searchpath:
    - pkg://dynfly.conf
  mode: MULTIRUN
  sweep:
    # one folder for the whole sweep (experiments change task_name, which must not move jobs elsewhere)
    dir: ${paths.log_dir}/sweeps/components/${now:%Y-%m-%d_%H-%M-%S_%f}
    subdir: ${hydra.job.num}
  sweeper:
    params:
      +experiment: mlp_head,bspline_head,bspline_dit,base_dyn
      seed: 0,1,2
  callbacks:
    aggregate:
      _target_: dynfly.aggregate.AggregateCallback
      sweep_dir: null

dynfly_table:
  name: components
  rows:
    MLP Head: {+experiment: mlp_head}
    B-spline Head: {+experiment: bspline_head}
    B-spline DiT: {+experiment: bspline_dit}
    DynFly Full: {+experiment: base_dyn}
  tables:
    - key: components
      title: Ablation of the trajectory modelling components
      paper: component_ablation
      splits: [test_unseen]
      metrics: [NDTW, SDTW, NE, SR, OSR, SPL]
