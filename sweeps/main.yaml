# Reproduces the paper's main comparison (Tables tab:unseen_results and tab:seen_results, and the per-protocol
# comparison of Figure fig:bar_full): every trajectory head (MLP, B-spline, Spline-DiT) over both front-ends
# (LongFly-style, SpatialFly-style), all trained with the Base Dyn loss, 3 seeds.
#   python -m dynfly.train -cd sweeps -cn main                  [debug=fast | scale=paper] [hydra/launcher=joblib]
defaults:
  - train
  - experiment: base_dyn
  - _self_

hydra:
  searchpath:
    - pkg://dynfly.conf
  mode: MULTIRUN
  sweep:
    dir: ${paths.log_dir}/sweeps/main/${now:%Y-%m-%d_%H-%M-%S_%f}
    subdir: ${hydra.job.num}
  sweeper:
    params:
      front_end: longfly,spatialfly
      head: mlp,bspline,spline_dit
      seed: 0,1,2
  callbacks:
    aggregate:
      _target_: dynfly.aggregate.AggregateCallback
      sweep_dir: null

dynfly_table:
  name: main
  rows:
    LongFly + MLP head: {front_end: longfly, head: mlp}
    LongFly + B-spline head: {front_end: longfly, head: bspline}
    LongFly + Spline-DiT (DynFly): {front_end: longfly, head: spline_dit}
    SpatialFly + MLP head: {front_end: spatialfly, head: mlp}
    SpatialFly + B-spline head: {front_end: spatialfly, head: bspline}
    SpatialFly + Spline-DiT: {front_end: spatialfly, head: spline_dit}
  tables:
    - key: main_unseen
      title: Results on the Test Unseen set
      paper: unseen
      splits: [test_unseen]
      metrics: [NDTW, SDTW, NE, SR, OSR, SPL]
    - key: main_seen
      title: Results on the Test Seen set (100% training data)
      paper: seen
      splits: [test_seen]
      metrics: [NE, SR, OSR, SPL]
    - key: main_protocols
      title: Full split across the unseen protocols
      splits: [test_unseen, unseen_object, unseen_map]
      difficulties: [full]
      metrics: [NDTW, SDTW, NE, SR, OSR, SPL]
