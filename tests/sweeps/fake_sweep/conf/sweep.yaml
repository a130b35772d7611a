# A sweep shaped like sweeps/*.yaml, over a stand-in task.
k: 1
seed: 0
out: ???
hydra:
  mode: MULTIRUN
  sweep:
    dir: ${out}/${now:%H-%M-%S-%f}
    subdir: ${hydra.job.num}
  sweeper:
    params:
      k: 1,2
      seed: 0,1
  callbacks:
    aggregate:
      _target_: dynfly.aggregate.AggregateCallback
      sweep_dir: null
dynfly_table:
  name: fake
  dataset: stand-in
  rows:
    K one: {k: 1}
    K two: {k: 2}
    K three: {k: 3}
  tables:
    - {key: fake, title: Stand-in, splits: [test_unseen], difficulties: [full], metrics: [SR, NE]}
