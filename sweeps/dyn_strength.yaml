# Reproduces the paper's dynamics-strength ablation (Table tab:ablation_dynamics_strength) and the trajectory
# quality under it (Table tab:traj_quality_dyn): DynFly with No / Weak / Base / Strong dynamic-aware loss weights
# (lambda_v, lambda_a, lambda_h = 0 / 0.1, 0.025, 0.025 / 0.2, 0.05, 0.05 / 0.4, 0.1, 0.1), Test Unseen, 3 seeds.
#   python -m dynfly.train -cd sweeps -cn dyn_strength          [debug=fast | scale=paper] [hydra/launcher=joblib]
defaults:
  - train
  - experiment: base_dyn
  - _self_

hydra:
  searchpath:
    - pkg://dynfly.conf
  mode: MULTIRUN
  sweep:
    dir: ${paths.log_dir}/sweeps/dyn_strength/${now:%Y-%m-%d_%H-%M-%S_%f}
    subdir: ${hydra.job.num}
  sweeper:
    params:
      loss: no_dyn,weak_dyn,dyn,strong_dyn
      seed: 0,1,2
  callbacks:
    aggregate:
      _target_: dynfly.aggregate.AggregateCallback
      sweep_dir: null

dynfly_table:
  name: dyn_strength
  rows:
    No Dyn: {loss: no_dyn}
    Weak Dyn: {loss: weak_dyn}
    Base Dyn: {loss: dyn}
    Strong Dyn: {loss: strong_dyn}
  tables:
    - key: dyn_strength
      title: Effect of the dynamics regularisation strength
      paper: dyn_strength
      splits: [test_unseen]
      metrics: [NDTW, SDTW, NE, SR, OSR, SPL]
    - key: traj_quality
      title: Trajectory quality under different dynamics regularisation strengths
      paper: traj_quality
      splits: [test_unseen]
      metrics: [SmoothMean, SmoothVar, TurnMean, TurnVar]
