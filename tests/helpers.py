"""Helpers shared by the tests: composing the dynfly config tree and running entry points in a subprocess."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, open_dict

REPO_ROOT = Path(__file__).resolve().parents[1]
CONF_DIR = REPO_ROOT / "conf"


@contextmanager
def composed(
    overrides: Sequence[str] = (), config_name: str = "train", output_dir: Path | None = None
) -> Iterator[DictConfig]:
    """The composed config (with the hydra node set, so ``${hydra:...}`` resolves); cleared afterwards."""
    GlobalHydra.instance().clear()
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
        cfg = compose(config_name=config_name, overrides=list(overrides), return_hydra_config=True)
        if output_dir is not None:
            with open_dict(cfg):
                cfg.hydra.runtime.output_dir = str(output_dir)
        HydraConfig().set_config(cfg)
        try:
            yield cfg
        finally:
            GlobalHydra.instance().clear()


def run_module(
    module: str, *args: str, cwd: Path = REPO_ROOT, env: dict | None = None, timeout: int = 600
) -> subprocess.CompletedProcess:
    """``python -m module args...`` in a subprocess; stdout+stderr captured (raises nothing)."""
    full_env = {**os.environ, **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=cwd,
        env=full_env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def options(group: str) -> list[str]:
    """Every option of a config group (its yaml file names)."""
    return sorted(p.stem for p in (CONF_DIR / group).glob("*.yaml"))
