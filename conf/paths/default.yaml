# Everything a run writes lives under output_dir (Hydra's run / job dir); generated data is cached under data_dir.
root_dir: ${oc.env:DYNFLY_ROOT,.}
data_dir: ${oc.env:DYNFLY_DATA_DIR,${paths.root_dir}/data}
log_dir: ${paths.root_dir}/logs
output_dir: ${hydra:runtime.output_dir}
