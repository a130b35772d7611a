# OpenUAV / TravelUAV episodes on disk (no simulator: open-loop evaluation only; closed loop needs AirSim).
_target_: dynfly.data.datamodule.DynflyDataModule
source:
  _target_: dynfly.data.openuav.OpenUAVSource
  root: ???                       # the folder holding <Map>/<uuid>/ and the split files
  split_files:
    train: trainset.json
    val: null                     # null: val_holdout of the training episodes (never a test split)
    test_seen: seen_valset.json
    unseen: unseen_valset.json    # split into unseen_map (unseen_maps) and unseen_object (the rest)
  val_holdout: 0.05               # with val null: this fraction of trainset's episodes is val, not trained on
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
