# Reproduces the paper's control-point sensitivity (Figure fig:ctrl_sensitivity): DynFly with N_cp = 2, 4, 8, 12
# B-spline control points (Test Unseen), 3 seeds. The paper prints no numbers for it, so no published row.
#   python -m dynfly.train -cd sweeps -cn control_points        [debug=fast | scale=paper] [hydra/launcher=joblib]
# Writes the table and the figure (metric vs n_ctrl, seed spread) as PNG and PDF into SWEEP_DIR/tables/.
defaults:
  - train
  - experiment: base_dyn
  - _self_

hydra:
  searchpath:
    - pkg://dynfly.conf
  mode: MULTIRUN
  sweep:
    dir: ${paths.log_dir}/sweeps/control_points/${now:%Y-%m-%d_%H-%M-%S_%f}
    subdir: ${hydra.job.num}
  sweeper:
    params:
      head.n_ctrl: 2,4,8,12
      seed: 0,1,2
  callbacks:
    aggregate:
      _target_: dynfly.aggregate.AggregateCallback
      sweep_dir: null

dynfly_table:
  name: control_points
  rows:
    N_cp = 2: {head.n_ctrl: 2}
    N_cp = 4: {head.n_ctrl: 4}
    N_cp = 8: {head.n_ctrl: 8}
    N_cp = 12: {head.n_ctrl: 12}
  tables:
    - key: control_points
      title: Sensitivity to the number of B-spline control points
      splits: [test_unseen]
      metrics: [NDTW, SDTW, NE, SR, OSR, SPL]
  figure:
    x: head.n_ctrl
    title: Control-point sensitivity
    split: test_unseen
    difficulty: full
    metrics: [NDTW, SDTW, NE, SR, OSR, SPL]
