"""The resume check (``dynfly.resume.check_resume_checkpoint``): a scheduler added or dropped since the checkpoint's
run is refused, and a relative ``ckpt_path`` is checked like an absolute one."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
import torch
from omegaconf import DictConfig, OmegaConf

from dynfly.build import build_module
from dynfly.errors import ConfigError, MissingFileError
from dynfly.resume import check_resume_checkpoint
from helpers import composed

#: the run being resumed: three epochs, so a one-epoch checkpoint leaves something to train
RUN = ["debug=fast", "trainer.max_epochs=3"]
COSINE = "torch.optim.lr_scheduler.CosineAnnealingLR"


@pytest.fixture(scope="module")
def small_module(tmp_path_factory: pytest.TempPathFactory) -> torch.nn.Module:
    with composed(RUN, output_dir=tmp_path_factory.mktemp("run")) as cfg:
        return build_module(cfg)


def save_checkpoint(path: Path, module: torch.nn.Module, cfg: DictConfig, scheduler: dict) -> Path:
    """A checkpoint after one epoch of a run with ``cfg``'s optim and the given (resolved) ``scheduler`` config."""
    path.parent.mkdir(parents=True, exist_ok=True)
    progress = {"current": {"ready": 1, "completed": 0, "started": 1, "processed": 1}}
    torch.save(
        {
            "state_dict": module.state_dict(),
            "dynfly_config": {
                "optim": OmegaConf.to_container(cfg.optim, resolve=True),
                "scheduler": scheduler,
            },
            "global_step": 6,
            "loops": {"fit_loop": {"epoch_progress": progress}},
        },
        path,
    )
    return path


def test_resuming_with_a_scheduler_the_checkpoints_run_had_none_of_is_refused(
    small_module: torch.nn.Module, tmp_path: Path
) -> None:
    """The check compared only the keys both sides have: scheduler=cosine resumed from a scheduler=none run
    (stored as {}) passed, and the resumed run trained without the schedule its config recorded."""
    with composed([*RUN, "scheduler=cosine"], output_dir=tmp_path) as cfg:
        path = save_checkpoint(tmp_path / "none.ckpt", small_module, cfg, scheduler={})
        with pytest.raises(ConfigError) as info:
            check_resume_checkpoint(str(path), small_module, cfg)
    assert str(info.value) == (
        f"ckpt_path={str(path)!r}: a resume restores the checkpoint's scheduler state, so its settings would not "
        "apply: the checkpoint's run had scheduler._partial_=None (now True), "
        f"scheduler._target_=None (now {COSINE!r}), scheduler.eta_min=None (now 1e-06), "
        "scheduler.interval=None (now 'step'); leave scheduler as it was, or start a new run without ckpt_path"
    )


def test_resuming_without_the_scheduler_the_checkpoints_run_had_is_refused(
    small_module: torch.nn.Module, tmp_path: Path
) -> None:
    """The other way round (a cosine checkpoint resumed with scheduler=none, {}): no key on both sides either."""
    with composed([*RUN, "scheduler=cosine"], output_dir=tmp_path) as cosine_cfg:
        cosine = OmegaConf.to_container(cosine_cfg.scheduler, resolve=True)
    with composed([*RUN, "scheduler=none"], output_dir=tmp_path) as cfg:
        path = save_checkpoint(tmp_path / "cosine.ckpt", small_module, cfg, scheduler=cosine)
        with pytest.raises(
            ConfigError, match=r"the checkpoint's run had scheduler\._partial_=True \(now None\)"
        ):
            check_resume_checkpoint(str(path), small_module, cfg)


@pytest.mark.parametrize("relative", ["runs/x.ckpt", "resume.ckpt"])
def test_a_relative_ckpt_path_is_checked(
    small_module: torch.nn.Module, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, relative: str
) -> None:
    """A prefix test for Lightning's ``registry...`` values loosened to ``startswith("r")`` let relative paths such
    as runs/x.ckpt through unchecked: a missing file and a changed scheduler must still be named."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(
        MissingFileError, match=rf"^ckpt_path='{re.escape(relative)}': no such checkpoint file$"
    ):
        check_resume_checkpoint(relative, small_module)
    with composed([*RUN, "scheduler=cosine"], output_dir=tmp_path) as cfg:
        save_checkpoint(tmp_path / relative, small_module, cfg, scheduler={})
        with pytest.raises(
            ConfigError,
            match=rf"^ckpt_path='{re.escape(relative)}': a resume restores the checkpoint's scheduler state",
        ):
            check_resume_checkpoint(relative, small_module, cfg)
        check_resume_checkpoint(relative, small_module)  # without the run's config: the weights fit
