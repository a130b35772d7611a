# Reproduces the paper's compatibility table (Table tab:dyn_module, Test Unseen, Full): the SpatialFly-style
# front-end with its own trajectory MLP against the same front-end with DynFly's motion layer (Spline-DiT +
# dynamic-aware loss), and the improvement between them. 3 seeds.
#   python -m dynfly.train -cd sweeps -cn compatibility         [debug=fast | scale=paper] [hydra/launcher=joblib]
defaults:
  - train
  - _self_

hydra:
  searchpath:
    - pkg://dynfly.conf
  mode: MULTIRUN
  sweep:
    dir: ${paths.log_dir}/sweeps/compatibility/${now:%Y-%m-%d_%H-%M-%S_%f}
    subdir: ${hydra.job.num}
  sweeper:
    params:
      +experiment: spatialfly,spatialfly_dyn
      seed: 0,1,2
  callbacks:
    aggregate:
      _target_: dynfly.aggregate.AggregateCallback
      sweep_dir: null

dynfly_table:
  name: compatibility
  rows:
    SpatialFly: {+experiment: spatialfly}
    SpatialFly +Dyn: {+experiment: spatialfly_dyn}
  tables:
    - key: compatibility
      title: Compatibility of DynFly's motion layer with SpatialFly
      paper: compatibility
      splits: [test_unseen]
      difficulties: [full]
      metrics: [NDTW, SDTW, NE, SR, OSR, SPL]
      improvement: {label: Improvement, of: SpatialFly +Dyn, over: SpatialFly}
