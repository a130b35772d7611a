"""Settings that used to fail deep inside a run, some only after the whole fit, are checked before anything is trained
(the eval settings, the data module's counts, the front-end / data pairing, a resume checkpoint, the optimizer and
the trainer), each with a :class:`ConfigError` that names the setting and its value."""

from __future__ import annotations

import functools
from pathlib import Path

import pytest
import torch

from dynfly.build import build_module, build_trainer, check_config
from dynfly.closed_loop import check_eval_settings
from dynfly.data.datamodule import DynflyDataModule
from dynfly.errors import ConfigError, MissingFileError
from dynfly.resume import check_resume_checkpoint
from helpers import composed


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (
            "eval.splits=[test_seen,test_unseen]",
            r"eval\.splits: unknown split\(s\) \['test_unseen'\]; known: train, val",
        ),
        ("eval.splits=[]", r"eval\.splits=\[\]: expected a non-empty list of splits"),
        ("eval.splits=test_seen", r"eval\.splits='test_seen': expected a non-empty list"),
        ("eval.max_steps=0", r"eval\.max_steps=0: expected an integer >= 1$"),
        ("eval.batch_size=abc", r"eval\.batch_size='abc': expected an integer >= 1$"),
        ("eval.execute=2.5", r"eval\.execute=2\.5: expected an integer >= 1$"),
        ("eval.max_episodes=0", r"eval\.max_episodes=0: expected an integer >= 1 \(or null\)"),
        ("eval.steps=0", r"eval\.steps=0: expected an integer >= 1 \(or null\)"),
        ("eval.plot_episodes=-1", r"eval\.plot_episodes=-1: expected an integer >= 0$"),
        ("eval.success_radius=0", r"eval\.success_radius=0: expected a finite number > 0"),
        ("eval.ndtw_eta=-3.0", r"eval\.ndtw_eta=-3\.0: expected a finite number > 0"),
        ("eval.stop_distance=inf", r"eval\.stop_distance=inf: expected a finite number > 0"),
        ("eval.device=tpu", r"eval\.device='tpu': unknown; known: auto, cpu, cuda, cuda:N"),
    ],
)
def test_a_bad_eval_setting_is_named(override: str, message: str, tmp_path: Path) -> None:
    with composed([override], output_dir=tmp_path) as cfg, pytest.raises(ConfigError, match=message):
        check_eval_settings(cfg.eval)


@pytest.mark.parametrize("config_name", ["train", "eval"])
def test_the_shipped_eval_settings_pass_and_give_the_device(config_name: str, tmp_path: Path) -> None:
    with composed(
        ["eval.max_episodes=3", "eval.steps=4"], config_name=config_name, output_dir=tmp_path
    ) as cfg:
        device = check_eval_settings(cfg.eval)
    assert device == torch.device("cuda" if torch.cuda.is_available() else "cpu")


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"batch_size": 0}, r"data\.batch_size=0: expected an integer >= 1"),
        ({"batch_size": True}, r"data\.batch_size=True: expected an integer >= 1"),
        ({"eval_batch_size": 0}, r"data\.eval_batch_size=0: expected an integer >= 1"),
        ({"history": -1}, r"data\.history=-1: expected an integer >= 0"),
        ({"horizon": 1}, r"data\.horizon=1: expected an integer >= 2"),
        ({"num_workers": -1}, r"data\.num_workers=-1: expected an integer >= 0"),
        ({"max_train_samples": 0}, r"data\.max_train_samples=0: expected an integer >= 1"),
        ({"fraction": 0}, r"data\.fraction=0: the share of the training split to keep, in \(0, 1\]"),
        ({"fraction": 1.5}, r"data\.fraction=1\.5: the share"),
        ({"fraction": "all"}, r"data\.fraction='all': the share"),
    ],
)
def test_a_bad_data_module_setting_is_named(settings: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        DynflyDataModule(source=object(), **settings)  # type: ignore[arg-type]


def test_the_data_module_keeps_good_settings() -> None:
    data = DynflyDataModule(source=object(), batch_size=8, fraction=0.25, max_val_samples=None)  # type: ignore[arg-type]
    assert (data.batch_size, data.eval_batch_size, data.fraction) == (8, 8, 0.25)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            ["+experiment=base_dyn", "front_end.history=2"],
            r"front_end\.history=2 differs from data\.history=4; leave it at its default, \$\{data\.history\}",
        ),
        (
            ["front_end=precomputed"],
            r"front_end=precomputed reads precomputed context .*'dynfly\.sim\.source\.EmbeddedSource'.*"
            r"pair it with data=features",
        ),
        (
            ["data=features", "data.source.path=features", "front_end=longfly"],
            r"data=features holds precomputed context, not the observations "
            r"front_end\._target_='dynfly\.front_ends\.longfly\.LongFlyFrontEnd'.*front_end=precomputed",
        ),
    ],
)
def test_a_front_end_that_cannot_read_the_data_is_named(
    overrides: list[str], message: str, tmp_path: Path
) -> None:
    with composed(overrides, output_dir=tmp_path) as cfg, pytest.raises(ConfigError, match=message):
        check_config(cfg)


def test_a_head_horizon_that_differs_from_the_datas_is_named(tmp_path: Path) -> None:
    """Unchecked, a head built for 10 waypoints was trained on 7-waypoint data (a shape error deep in the loss, or
    a head whose basis no longer matched the data it was scored on)."""
    with composed(["debug=fast", "head.horizon=10"], output_dir=tmp_path) as cfg:
        assert int(cfg.data.horizon) == 7
        with pytest.raises(
            ConfigError,
            match=r"^head\.horizon=10 differs from data\.horizon=7; set the top-level `horizon`$",
        ):
            check_config(cfg)


def test_matching_front_ends_and_data_pass(tmp_path: Path) -> None:
    for overrides in (
        ["data=features", "data.source.path=features", "front_end=precomputed"],
        ["+experiment=base_dyn"],
        ["front_end=spatialfly"],
    ):
        with composed(overrides, output_dir=tmp_path) as cfg:
            check_config(cfg)


@pytest.fixture(scope="module")
def small_module(tmp_path_factory: pytest.TempPathFactory):
    with composed(["+experiment=base_dyn", "debug=fast"], output_dir=tmp_path_factory.mktemp("run")) as cfg:
        return build_module(cfg)


def test_a_resume_checkpoint_is_checked_before_the_fit(small_module, tmp_path: Path) -> None:
    check_resume_checkpoint(None, small_module)
    check_resume_checkpoint("last", small_module)  # Lightning's own value: left to Lightning
    good = tmp_path / "good.ckpt"
    torch.save({"state_dict": small_module.state_dict()}, good)
    check_resume_checkpoint(str(good), small_module)

    missing = tmp_path / "absent.ckpt"
    with pytest.raises(
        MissingFileError, match=r"^ckpt_path='.*absent\.ckpt': no such checkpoint file$"
    ) as info:
        check_resume_checkpoint(str(missing), small_module)
    assert isinstance(info.value, FileNotFoundError) and isinstance(info.value, ConfigError)
    with pytest.raises(ConfigError, match=r"ckpt_path='.*': a directory; name the checkpoint file in it"):
        check_resume_checkpoint(str(tmp_path), small_module)

    state = dict(small_module.state_dict())
    key = next(k for k in state if k.startswith("head.") and state[k].ndim == 2)
    state[key] = torch.zeros(state[key].shape[0] + 1, state[key].shape[1])
    del state[next(k for k in state if k.startswith("front_end."))]
    other = tmp_path / "other.ckpt"
    torch.save({"state_dict": state}, other)
    with pytest.raises(ConfigError) as info:
        check_resume_checkpoint(str(other), small_module)
    message = str(info.value)
    assert message.startswith(f"ckpt_path={str(other)!r}: the weights do not fit this MotionModule")
    assert "missing ['front_end." in message
    shape = tuple(small_module.state_dict()[key].shape)
    assert f"{key}: checkpoint {(shape[0] + 1, shape[1])} vs model {shape}" in message


def test_a_bad_optimizer_setting_is_named_when_the_fit_builds_it(small_module) -> None:
    small_module.optimizer_factory = functools.partial(torch.optim.AdamW, lr="abc", weight_decay=0.01)
    with pytest.raises(
        ConfigError, match=r"^optim: cannot build AdamW with \{'lr': 'abc', 'weight_decay': 0\.01\}: "
    ):
        small_module.configure_optimizers()


@pytest.mark.parametrize(
    ("override", "message"),
    [
        (
            "optim._target_=torch.optim.AdamWW",
            r"^optim: cannot build 'torch\.optim\.AdamWW': Error loading 'torch\.optim\.AdamWW'",
        ),
        (
            "scheduler=cosine scheduler._target_=torch.optim.lr_scheduler.Nope",
            r"^scheduler: cannot build 'torch\.optim\.lr_scheduler\.Nope': Error loading",
        ),
    ],
)
def test_an_optimizer_or_scheduler_that_cannot_be_found_is_named(
    override: str, message: str, tmp_path: Path
) -> None:
    """These were Hydra's InstantiationException, not the one-line error of every other group."""
    with (
        composed(["debug=fast", *override.split()], output_dir=tmp_path) as cfg,
        pytest.raises(ConfigError, match=message),
    ):
        build_module(cfg)


def test_a_bad_trainer_setting_is_named(tmp_path: Path) -> None:
    with (
        composed(["debug=fast", "trainer.gradient_clip_algorithm=sideways"], output_dir=tmp_path) as cfg,
        pytest.raises(ConfigError, match=r"^trainer: cannot build 'lightning\.pytorch\.Trainer'.*sideways"),
    ):
        build_trainer(cfg, logger=False)


def _resume_checkpoint(tmp_path: Path, module, cfg, epochs: int = 1, steps: int = 6, **optim) -> Path:
    """A checkpoint as Lightning writes it at the end of epoch ``epochs`` - 1, from a run with ``cfg``'s optim
    (``optim`` keys replaced)."""
    from omegaconf import OmegaConf

    config = {
        "optim": {**OmegaConf.to_container(cfg.optim, resolve=True), **optim},
        "scheduler": OmegaConf.to_container(cfg.scheduler, resolve=True),
    }
    progress = {"current": {"ready": epochs, "completed": epochs - 1, "started": epochs, "processed": epochs}}
    path = tmp_path / f"resume-{epochs}-{steps}-{len(optim)}.ckpt"
    torch.save(
        {
            "state_dict": module.state_dict(),
            "dynfly_config": config,
            "global_step": steps,
            "loops": {"fit_loop": {"epoch_progress": progress}},
        },
        path,
    )
    return path


def test_a_resume_must_leave_the_optimizer_as_it_was_and_something_to_train(
    small_module, tmp_path: Path
) -> None:
    """Lightning restores the optimizer state: a changed optim.lr trained on at the old rate while the new run's
    config recorded the new one; a checkpoint already at trainer.max_epochs trained 0 steps (or crashed)."""
    overrides = ["+experiment=base_dyn", "debug=fast", "trainer.max_epochs=3"]
    with composed(overrides, output_dir=tmp_path) as cfg:
        check_resume_checkpoint(str(_resume_checkpoint(tmp_path, small_module, cfg)), small_module, cfg)
        changed = _resume_checkpoint(tmp_path, small_module, cfg, lr=0.1)
        with pytest.raises(
            ConfigError,
            match=r"a resume restores the checkpoint's optim state, so its settings would not apply: the "
            r"checkpoint's run had optim\.lr=0\.1 \(now 0\.0005\)",
        ):
            check_resume_checkpoint(str(changed), small_module, cfg)
        done = _resume_checkpoint(tmp_path, small_module, cfg, epochs=3)
        with pytest.raises(
            ConfigError, match=r"has trained 3 epoch\(s\) and trainer\.max_epochs=3 leaves nothing to train"
        ):
            check_resume_checkpoint(str(done), small_module, cfg)
    with (
        composed([*overrides, "trainer.max_epochs=-1", "trainer.max_steps=6"], output_dir=tmp_path) as cfg,
        pytest.raises(ConfigError, match=r"has trained 6 step\(s\) and trainer\.max_steps=6"),
    ):
        check_resume_checkpoint(str(done), small_module, cfg)


def test_a_resume_must_leave_the_scheduler_as_it_was(small_module, tmp_path: Path) -> None:
    """Lightning restores the scheduler state too: a changed gamma (scheduler/step.yaml's is 0.1) would not apply."""
    overrides = ["+experiment=base_dyn", "debug=fast", "trainer.max_epochs=3", "scheduler=step"]
    with composed(overrides, output_dir=tmp_path) as cfg:
        path = _resume_checkpoint(tmp_path, small_module, cfg)
        check_resume_checkpoint(str(path), small_module, cfg)
        cfg.scheduler.gamma = 0.5
        with pytest.raises(
            ConfigError,
            match=r"restores the checkpoint's scheduler state.*scheduler\.gamma=0\.1 \(now 0\.5\)",
        ):
            check_resume_checkpoint(str(path), small_module, cfg)


def test_an_unknown_eval_key_and_an_execute_past_the_horizon_are_named(tmp_path: Path) -> None:
    """A misspelt +eval.max_step=5 was silently ignored; eval.execute=10 flew 7 waypoints while recording 10."""
    with (
        composed(["+eval.max_step=5"], output_dir=tmp_path) as cfg,
        pytest.raises(
            ConfigError, match=r"^eval: unknown setting\(s\) \['max_step'\]; known: splits, max_episodes"
        ),
    ):
        check_eval_settings(cfg.eval)
    with composed(["eval.execute=10"], output_dir=tmp_path) as cfg:
        check_eval_settings(cfg.eval)  # no horizon given: not checked
        with pytest.raises(ConfigError, match=r"^eval\.execute=10: at most horizon=7"):
            check_eval_settings(cfg.eval, horizon=7)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["seed=abc"], r"^seed='abc': expected an integer >= 0$"),
        (["policy=expret"], r"^policy='expret': unknown; known: model, expert$"),
        (["trainer.max_epochs=0"], r"^trainer\.max_epochs=0 trains nothing"),
        (["trainer.max_steps=0"], r"^trainer\.max_steps=0 trains nothing \(-1 or null: no limit\)$"),
        (["closed_loop=false", "eval.steps=0"], r"^eval\.steps=0: expected an integer >= 1 \(or null\)$"),
        (
            ["data=openuav"],
            r"^data\.source\.root is required \(it is \?\?\? in the config\): set data\.source\.root=",
        ),
        (  # was silently ignored: only a head with the fast path reads inference.* from its yaml
            ["head=mlp", "inference.dtype=bfloat16"],
            r"^inference\.dtype='bfloat16': the MLPHead has no inference_dtype",
        ),
        (
            ["head=bspline", "inference.cuda_graph=true"],
            r"^inference\.cuda_graph=True: the BSplineHead has no",
        ),
    ],
)
def test_train_names_these_before_it_fits(overrides: list[str], message: str, tmp_path: Path) -> None:
    """seed=abc and data=openuav without a root were tracebacks; max_epochs=0 or max_steps=0 trained nothing and
    said it trained; eval.steps=0 with closed_loop=false named head.steps at the sanity check."""
    from dynfly.train import train

    with (
        composed(["debug=fast", *overrides], output_dir=tmp_path) as cfg,
        pytest.raises(ConfigError, match=message),
    ):
        train(cfg)


def test_the_shipped_inference_settings_pass_for_every_head(tmp_path: Path) -> None:
    from dynfly.heads.inference import check_fast_paths_asked

    for head in ("mlp", "bspline", "spline_dit", "fixed", "random"):
        with composed([f"head={head}", "debug=fast"], output_dir=tmp_path) as cfg:
            check_fast_paths_asked(build_module(cfg).head, cfg.inference)
    with composed(["head=spline_dit", "debug=fast", "inference.dtype=bfloat16"], output_dir=tmp_path) as cfg:
        module = build_module(cfg)
        check_fast_paths_asked(module.head, cfg.inference)
    assert module.head.inference_dtype == "bfloat16"


def test_sampler_steps_for_a_head_without_a_sampler_are_warned_about(tmp_path: Path) -> None:
    from dynfly.closed_loop import steps_unused

    with composed(["head=mlp", "debug=fast"], output_dir=tmp_path) as cfg:
        mlp = build_module(cfg)
    assert (
        steps_unused(mlp, 4)
        == "eval.steps=4 has no effect: the MLPHead has no sampler (it plans in one pass)"
    )
    assert steps_unused(mlp, None) is None
    with composed(["head=spline_dit", "debug=fast"], output_dir=tmp_path) as cfg:
        assert steps_unused(build_module(cfg), 4) is None


class _RecordingSource:
    """A source of ten samples per split that records the fraction each split was asked for."""

    name = "recording"

    def __init__(self) -> None:
        self.fractions: dict[str, float] = {}

    def dataset(self, split: str, horizon: int, history: int, fraction: float = 1.0) -> list[int]:
        self.fractions[split] = fraction
        return list(range(10))


def test_the_data_fraction_is_the_training_splits_and_sample_limits_spread_evenly() -> None:
    source = _RecordingSource()
    data = DynflyDataModule(source=source, fraction=0.25, max_train_samples=4, max_val_samples=3)  # type: ignore[arg-type]
    train, val, test = data.dataset("train"), data.dataset("val"), data.dataset("test_seen")
    assert source.fractions == {"train": 0.25, "val": 1.0, "test_seen": 1.0}
    assert list(train) == [0, 2, 5, 7] and list(val) == [0, 3, 6]  # every 10/4-th and 10/3-th sample
    assert list(test) == list(range(10))  # no limit for test splits
