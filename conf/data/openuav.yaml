# OpenUAV / TravelUAV episodes on disk (no simulator: open-loop evaluation only; closed loop needs AirSim).
_target_: dynfly.data.datamodule.DynflyDataModule
source:
  _target_: dynfly.data.openuav.OpenUAVSource
  root: ???                       # the folder holding <Map>/<uuid>/ and the split files
  split_files:
    train: trainset.json
    val: seen_valset.json
    test_seen: seen_valset.json
    unseen: unseen_valset.json    # split into unseen_map (unseen_maps) and unseen_object (the rest)
  strict: false                   # true: any unreadable record is an error (file, field, value)
  load_depth: true
  load_rgb: false
  unseen_maps: [Carla_Town03, ModularPark]
  view_size: 16                   # depth views resized (area) to view_size x view_size
horizon: ${horizon}
history: 4
batch_size: 64
num_workers: 0
fraction: 1.0
