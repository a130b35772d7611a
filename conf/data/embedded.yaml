# The embedded OpenUAV-like benchmark: procedurally generated cities, expert reference paths, five FOV-90 depth /
# semantic views by ray casting. Generated once per generator setting and cached under `root` (a changed setting
# regenerates; a partial or stale cache is rebuilt). The default generates in well under a minute on 2 cores.
# Tiny setting (smoke runs, ~1 s to generate): source.n_maps=3, source.unseen_maps=1, source.map_size=200,
#   source.path_length=[40,160], source.episodes={train:6,val:2,test_seen:3,unseen_map:3,unseen_object:3}
_target_: dynfly.data.datamodule.DynflyDataModule
source:
  _target_: dynfly.sim.source.EmbeddedSource
  root: ${paths.data_dir}/embedded
  seed: 0                      # the world's own seed (independent of the training seed)
  n_maps: 8                    # Town01..Town08
  unseen_maps: 2               # the last maps, held out for unseen_map
  unseen_categories: [statue, fountain, tent]   # held out for unseen_object
  map_size: 480.0              # metres per side
  path_length: [80.0, 500.0]   # reference length range (m); easy <= 250 < hard
  resolution: 16               # pixels per side of each view
  block: [35.0, 55.0]          # city block side range (m)
  street: [12.0, 18.0]         # street width range (m)
  stop_distance: ${eval.stop_distance}   # the expert path ends where the detector first fires
  drone_radius: 0.5
  progress: true
  episodes:
    train: 120                 # ~6k training samples (one per image frame but the last)
    val: 40
    test_seen: 40
    unseen_map: 40
    unseen_object: 40
horizon: ${horizon}
history: 4
batch_size: 64
num_workers: 0
fraction: 1.0
