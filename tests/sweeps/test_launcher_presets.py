"""The SLURM presets: valid YAML with the submitit plugin's keys; composed when the plugin is installed."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

CONF = Path(__file__).resolve().parents[2] / "conf"
# hydra-submitit-launcher 1.2.0: BaseQueueConf + SlurmQueueConf fields
SLURM_KEYS = {
    "_target_",
    "submitit_folder",
    "timeout_min",
    "cpus_per_task",
    "gpus_per_node",
    "tasks_per_node",
    "mem_gb",
    "nodes",
    "name",
    "stderr_to_stdout",
    "partition",
    "qos",
    "comment",
    "constraint",
    "exclude",
    "gres",
    "cpus_per_gpu",
    "gpus_per_task",
    "mem_per_gpu",
    "mem_per_cpu",
    "account",
    "signal_delay_s",
    "max_num_timeout",
    "additional_parameters",
    "array_parallelism",
    "setup",
}
TARGET = "hydra_plugins.hydra_submitit_launcher.submitit_launcher.SlurmLauncher"
HAS_SUBMITIT = importlib.util.find_spec("hydra_plugins.hydra_submitit_launcher") is not None


@pytest.mark.parametrize("name", ["slurm_gpu", "slurm_ddp"])
def test_preset_keys(name: str) -> None:
    path = CONF / "hydra" / "launcher" / f"{name}.yaml"
    assert path.read_text().startswith("# @package hydra.launcher\n")
    cfg = OmegaConf.to_container(OmegaConf.load(path), resolve=False)
    assert cfg.pop("defaults") == ["submitit_slurm"]
    assert set(cfg) <= SLURM_KEYS, f"unknown submitit keys {set(cfg) - SLURM_KEYS}"
    assert cfg["_target_"] == TARGET
    assert cfg["submitit_folder"] == "${hydra.sweep.dir}/.submitit/%j"


def test_gpu_preset_is_one_gpu_per_job() -> None:
    cfg = OmegaConf.load(CONF / "hydra" / "launcher" / "slurm_gpu.yaml")
    assert (cfg.nodes, cfg.tasks_per_node, cfg.gpus_per_node) == (1, 1, 1)


def test_ddp_preset_ties_tasks_to_devices() -> None:
    cfg = OmegaConf.to_container(
        OmegaConf.load(CONF / "hydra" / "launcher" / "slurm_ddp.yaml"), resolve=False
    )
    assert cfg["tasks_per_node"] == cfg["gpus_per_node"] == "${trainer.devices}"
    assert cfg["nodes"] == "${trainer.num_nodes}"


@pytest.mark.skipif(not HAS_SUBMITIT, reason="hydra-submitit-launcher is not installed")
def test_ddp_preset_composes_with_the_trainer() -> None:
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
            cfg = compose(
                "train",
                overrides=[
                    "hydra/launcher=slurm_ddp",
                    "trainer=ddp",
                    "trainer.devices=8",
                    "trainer.num_nodes=2",
                ],
                return_hydra_config=True,
            )
    finally:
        GlobalHydra.instance().clear()
    launcher = cfg.hydra.launcher
    assert (launcher.tasks_per_node, launcher.gpus_per_node, launcher.nodes) == (8, 8, 2)
