"""``dynfly.evaluate`` records its effective ``eval`` settings and the device the closed loop ran on, logs each
setting that differs from the checkpoint's training run, and warns about a CUDA graph it cannot use."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import pytest
import torch
from ckpt_factory import make_checkpoint
from omegaconf import DictConfig

from dynfly.evaluate import eval_differences, evaluate
from helpers import composed


@pytest.fixture(scope="module")
def fast_ckpt(tmp_path_factory) -> Path:
    """A checkpoint of a ``debug=fast`` run: its closed loop flew eval.max_steps=12 on 3 episodes per split."""
    return make_checkpoint(
        tmp_path_factory.mktemp("eval_settings") / "fast.ckpt", ["debug=fast", "head=mlp"]
    )[0]


def test_differences_are_one_line_per_setting() -> None:
    run = {"max_steps": 12, "steps": None, "splits": ["a", "b"], "execute": 5}
    this = {"max_steps": 200, "steps": 2, "splits": ["a", "b"], "execute": 5, "device": "auto"}
    assert eval_differences(run, this) == [
        "the training run's closed loop used eval.max_steps=12; this evaluation uses 200",
        "the training run's closed loop used eval.steps=null; this evaluation uses 2",
    ]  # `device` is absent from the run's config (older checkpoints): not compared


def test_metrics_record_the_eval_settings_and_the_log_names_the_differences(
    fast_ckpt: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    overrides = [
        f"ckpt_path={fast_ckpt}",
        "eval.splits=[test_seen]",
        "eval.max_episodes=1",
        "eval.steps=2",
        "eval.plot_episodes=0",
        "eval.device=cpu",
    ]
    with composed(overrides, config_name="eval", output_dir=tmp_path) as cfg, caplog.at_level(logging.INFO):
        evaluate(cfg)
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written["eval"]["steps"] == 2 and written["eval"]["max_steps"] == 200  # eval.yaml's default, kept
    assert written["eval"]["splits"] == ["test_seen"] and written["eval"]["device"] == "cpu"
    assert written["closed_loop_device"] == "cpu"
    assert written["warnings"] == [
        "eval.steps=2 has no effect: the MLPHead has no sampler (it plans in one pass)"
    ]
    said = [r.getMessage() for r in caplog.records if r.getMessage().startswith("the training run's")]
    assert said == [
        "the training run's closed loop used eval.splits=[test_seen,unseen_map,unseen_object]; this evaluation "
        "uses [test_seen]",
        "the training run's closed loop used eval.max_episodes=3; this evaluation uses 1",
        "the training run's closed loop used eval.max_steps=12; this evaluation uses 200",
        "the training run's closed loop used eval.steps=null; this evaluation uses 2",
        "the training run's closed loop used eval.plot_episodes=2; this evaluation uses 0",
        "the training run's closed loop used eval.device=auto; this evaluation uses cpu",
    ]


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the CPU-only behaviour")
def test_a_cuda_graph_on_a_cpu_only_machine_is_warned_and_recorded(
    fast_ckpt: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    dit = make_checkpoint(tmp_path / "dit.ckpt", ["debug=fast", "head=spline_dit"])[0]
    overrides = [
        f"ckpt_path={dit}",
        "eval.splits=[test_seen]",
        "eval.max_episodes=1",
        "eval.max_steps=2",
        "eval.plot_episodes=0",
        "inference.cuda_graph=true",
    ]
    with (
        composed(overrides, config_name="eval", output_dir=tmp_path) as cfg,
        caplog.at_level(logging.WARNING),
    ):
        evaluate(cfg)
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written["inference"] == {"cuda_graph": True} and written["closed_loop_device"] == "cpu"
    (warning,) = written["warnings"]
    assert warning.startswith("inference.cuda_graph=true has no effect: the closed loop runs on the cpu")
    assert warning in caplog.text


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the CPU-only behaviour")
def test_eval_device_cuda_without_cuda_is_a_config_error(fast_ckpt: Path, tmp_path: Path) -> None:
    from dynfly.errors import ConfigError

    with (
        composed(
            [f"ckpt_path={fast_ckpt}", "eval.device=cuda"], config_name="eval", output_dir=tmp_path
        ) as cfg,
        pytest.raises(ConfigError, match=r"eval\.device='cuda': CUDA is not available"),
    ):
        evaluate(cfg)


class _Built(Exception):
    """Raised by the spy once the data module is built: nothing after it is under test."""


@pytest.mark.parametrize(
    ("data_overrides", "seed", "n_maps"),
    [
        ([], 0, 3),  # no `data` given: the checkpoint's own world (debug=fast's tiny one)
        (["+data=embedded", "data.source.seed=1"], 1, 8),  # replaced whole: data/embedded.yaml's 8 maps
    ],
)
def test_a_data_override_is_the_world_the_evaluation_builds(
    fast_ckpt: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    data_overrides: list[str],
    seed: int,
    n_maps: int,
) -> None:
    """``run_cfg.data = cfg.data`` deleted: ``+data=embedded data.source.seed=1`` on evaluate was silently ignored
    and the checkpoint's own world flown instead."""
    import dynfly.build

    built: list[object] = []
    real = dynfly.build.build_datamodule

    def spy(cfg: DictConfig) -> None:
        built.append(real(cfg).source)
        raise _Built

    monkeypatch.setattr(dynfly.build, "build_datamodule", spy)
    overrides = [f"ckpt_path={fast_ckpt}", "eval.device=cpu", *data_overrides]
    with composed(overrides, config_name="eval", output_dir=tmp_path) as cfg, pytest.raises(_Built):
        evaluate(cfg)
    (source,) = built
    assert type(source).__name__ == "EmbeddedSource"
    assert (source.config.seed, source.config.n_maps) == (seed, n_maps)
