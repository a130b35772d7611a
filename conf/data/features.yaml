# Precomputed front-end features (python -m dynfly.export_features); pair with front_end=precomputed.
_target_: dynfly.data.datamodule.DynflyDataModule
source:
  _target_: dynfly.data.features.FeaturesSource
  path: ???                       # the folder holding manifest.json and the safetensors shards
horizon: ${horizon}
history: 4
batch_size: 64
num_workers: 0
fraction: 1.0
