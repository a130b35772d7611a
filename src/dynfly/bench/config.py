"""The composed run config the training, closed-loop, memory and quality sections measure (``conf/train.yaml``)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from omegaconf import DictConfig

#: overrides every benchmark config gets: nothing is logged, checkpointed or drawn.
QUIET: tuple[str, ...] = ("logger=none", "eval.plot_episodes=0", "data.source.progress=false")


def conf_dir() -> Path:
    """The packaged Hydra config tree (``dynfly/conf``)."""
    import dynfly

    return Path(dynfly.__file__).resolve().parent / "conf"


def compose_train(overrides: Sequence[str] = ()) -> DictConfig:
    """``conf/train.yaml`` with :data:`QUIET` and ``overrides`` applied (Hydra's compose API, no run dir)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        GlobalHydra.instance().clear()
    with initialize_config_dir(version_base="1.3", config_dir=str(conf_dir())):
        return compose(config_name="train", overrides=[*QUIET, *overrides])
