"""Every option of every config group composes, and the model-building ones instantiate."""

from __future__ import annotations

import os

import pytest
from hydra.utils import instantiate

from dynfly.build import build_datamodule, build_front_end, build_head, build_module, check_config
from dynfly.closed_loop import check_eval_settings
from dynfly.errors import ConfigError
from helpers import composed, options

MODEL_GROUPS = ("head", "front_end", "loss")


@pytest.mark.parametrize("head", options("head"))
def test_every_head_builds(head: str, tmp_path) -> None:
    with composed([f"head={head}", "debug=fast"], output_dir=tmp_path) as cfg:
        built = build_head(cfg)
        assert built.horizon == cfg.horizon


@pytest.mark.parametrize("front_end", [o for o in options("front_end") if o != "precomputed"])
def test_every_front_end_builds(front_end: str, tmp_path) -> None:
    with composed([f"front_end={front_end}", "debug=fast"], output_dir=tmp_path) as cfg:
        assert build_front_end(cfg).context_dim == cfg.front_end.context_dim


@pytest.mark.parametrize("experiment", options("experiment"))
def test_every_experiment_builds_a_module(experiment: str, tmp_path) -> None:
    with composed([f"+experiment={experiment}", "debug=fast"], output_dir=tmp_path) as cfg:
        module = build_module(cfg)
        check_eval_settings(cfg.eval)
        assert cfg.task_name == experiment
        assert module.config["horizon"] == cfg.horizon


@pytest.mark.parametrize(
    "group", ["loss", "optim", "scheduler", "trainer", "callbacks", "scale", "debug", "rollout"]
)
def test_every_option_composes(group: str, tmp_path) -> None:
    for option in options(group):
        with composed([f"{group}={option}"], output_dir=tmp_path) as cfg:
            if group == "loss":
                instantiate(cfg.loss)
            elif group == "trainer" and option in ("default", "cpu"):
                instantiate(cfg.trainer, logger=False, enable_progress_bar=False)
            elif group == "callbacks":
                assert all(instantiate(node) is not None for node in cfg.callbacks.values() if node)


@pytest.mark.parametrize("logger", ["csv", "wandb", "none"])
def test_loggers_construct(logger: str, tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("WANDB_MODE", "disabled")
    from dynfly.build import build_named

    with composed([f"logger={logger}"], output_dir=tmp_path) as cfg:
        built = build_named(cfg.logger, "logger")
        assert [type(b).__name__ for b in built] == {
            "csv": ["CSVLogger"],
            "wandb": ["WandbLogger"],
            "none": [],
        }[logger]


NO_DYN, BASE_DYN = (0.0, 0.0, 0.0), (0.2, 0.05, 0.05)


@pytest.mark.parametrize(
    ("experiment", "front_end", "head", "dyn"),
    [  # the paper's tables: component ablation, dynamics strength, compatibility
        ("mlp_head", "LongFlyFrontEnd", "MLPHead", NO_DYN),
        ("bspline_head", "LongFlyFrontEnd", "BSplineHead", NO_DYN),
        ("bspline_dit", "LongFlyFrontEnd", "SplineDiTHead", NO_DYN),
        ("base_dyn", "LongFlyFrontEnd", "SplineDiTHead", BASE_DYN),
        ("no_dyn", "LongFlyFrontEnd", "SplineDiTHead", NO_DYN),
        ("weak_dyn", "LongFlyFrontEnd", "SplineDiTHead", (0.1, 0.025, 0.025)),
        ("strong_dyn", "LongFlyFrontEnd", "SplineDiTHead", (0.4, 0.1, 0.1)),
        ("spatialfly", "SpatialFlyFrontEnd", "MLPHead", NO_DYN),
        ("spatialfly_dyn", "SpatialFlyFrontEnd", "SplineDiTHead", BASE_DYN),
    ],
)
def test_each_experiment_is_its_table_row(experiment, front_end, head, dyn, tmp_path) -> None:
    """The front-end, head and (velocity, acceleration, heading) weights of each experiment; position, target
    anchor and flow matching keep the paper's 1.0 / 0.1 / 1.0 in every one."""
    with composed([f"+experiment={experiment}"], output_dir=tmp_path) as cfg:
        assert cfg.front_end._target_.rsplit(".", 1)[-1] == front_end
        assert cfg.head._target_.rsplit(".", 1)[-1] == head
        assert (cfg.loss.vel, cfg.loss.acc, cfg.loss.head) == pytest.approx(dyn)
        assert (cfg.loss.pos, cfg.loss.tar, cfg.loss.fm) == pytest.approx((1.0, 0.1, 1.0))
        assert cfg.task_name == experiment


def test_a_logger_or_callback_that_cannot_be_built_is_named(tmp_path) -> None:
    """logger=tensorboard without the package was Hydra's multi-line instantiate error."""
    from omegaconf import OmegaConf

    from dynfly.build import build_named

    group = OmegaConf.create({"off": None, "bad": {"_target_": "builtins.int", "x": "abc"}})
    with pytest.raises(ConfigError, match=r"^callbacks\.bad: cannot build 'builtins\.int': .*'x'"):
        build_named(group, "callbacks")


@pytest.mark.parametrize(("env", "mode"), [(None, "offline"), ("disabled", "disabled"), ("online", "online")])
def test_wandb_runs_offline_unless_wandb_mode_says_otherwise(env, mode, tmp_path, monkeypatch) -> None:
    """``offline: true`` made Lightning set WANDB_MODE=dryrun itself, so WANDB_MODE=disabled still wrote a run."""
    from dynfly.build import build_named

    if env is None:
        monkeypatch.delenv("WANDB_MODE", raising=False)
    else:
        monkeypatch.setenv("WANDB_MODE", env)
    with composed(["logger=wandb"], output_dir=tmp_path) as cfg:
        (logger,) = build_named(cfg.logger, "logger")
    assert logger._wandb_init["mode"] == mode and not logger._offline
    if env == "disabled":
        logger.log_metrics({"x": 1.0})
        assert os.environ["WANDB_MODE"] == "disabled" and not (tmp_path / "wandb").exists()


def test_embedded_data_builds(tmp_path) -> None:
    with composed(["debug=fast"], output_dir=tmp_path) as cfg:
        datamodule = build_datamodule(cfg)
        assert datamodule.horizon == cfg.horizon == cfg.head.horizon


@pytest.mark.parametrize("n_ctrl", [2, 4, 8, 12])
def test_control_point_counts_build(n_ctrl: int, tmp_path) -> None:
    with composed([f"head.n_ctrl={n_ctrl}", "debug=fast"], output_dir=tmp_path) as cfg:
        head = build_head(cfg)
        assert head.basis.shape == (cfg.horizon, n_ctrl)


def test_explicit_degree_at_least_n_ctrl_is_a_clear_error(tmp_path) -> None:
    with (
        composed(["head.n_ctrl=4", "head.degree=4", "debug=fast"], output_dir=tmp_path) as cfg,
        pytest.raises((ConfigError, ValueError), match=r"degree"),
    ):
        build_head(cfg)


def test_horizon_below_two_is_a_clear_error(tmp_path) -> None:
    with (
        composed(["horizon=1", "debug=fast"], output_dir=tmp_path) as cfg,
        pytest.raises(ConfigError, match="horizon"),
    ):
        check_config(cfg)


def test_unknown_head_lists_the_known_ones(tmp_path) -> None:
    from hydra.errors import MissingConfigException

    with pytest.raises(MissingConfigException) as info, composed(["head=no_such_head"], output_dir=tmp_path):
        pass
    message = str(info.value)
    assert "no_such_head" in message
    for known in ("mlp", "bspline", "spline_dit"):
        assert known in message


@pytest.mark.parametrize("data", options("data"))
def test_debug_fast_shrinks_only_the_embedded_world(data: str, tmp_path) -> None:
    with composed([f"data={data}", "debug=fast"], output_dir=tmp_path) as cfg:
        source = cfg.data.source
        assert ("n_maps" in source) == (data == "embedded")
        if data == "embedded":
            assert source.n_maps == 3 and source.episodes.train == 6
        assert cfg.data.max_train_samples == 96


def test_the_inference_node_sets_the_heads_fast_paths_and_a_head_setting_wins(tmp_path) -> None:
    """``inference.*`` reaches the Spline-DiT's constructor; ``head.<attribute>`` still sets one head's own."""
    with composed(["inference.dtype=bfloat16", "inference.torch_compile=true"], output_dir=tmp_path) as cfg:
        head = build_head(cfg)
    assert (head.inference_dtype, head.cuda_graph, head.torch_compile) == ("bfloat16", False, True)
    with composed(["inference.dtype=bfloat16", "head.inference_dtype=float32"], output_dir=tmp_path) as cfg:
        assert build_head(cfg).inference_dtype == "float32"
    with composed([], output_dir=tmp_path) as cfg:
        head = build_head(cfg)
    assert (head.inference_dtype, head.cuda_graph, head.torch_compile) == ("float32", False, False)


def test_inference_settings_on_a_built_head_name_what_cannot_work(tmp_path) -> None:
    from dynfly.heads.inference import apply_inference_settings

    with composed(["head=spline_dit"], output_dir=tmp_path) as cfg:
        dit = build_head(cfg)
    settings = {"dtype": "bfloat16", "cuda_graph": None, "torch_compile": None}
    assert (
        apply_inference_settings(dit, settings) == {"dtype": "bfloat16"} and dit.inference_dtype == "bfloat16"
    )
    with pytest.raises(ConfigError, match=r"inference.dtype='float16': unknown; known: float32, bfloat16"):
        apply_inference_settings(dit, {"dtype": "float16"})
    with pytest.raises(ConfigError, match=r"inference.graphs=True: unknown setting; known: dtype"):
        apply_inference_settings(dit, {"graphs": True})
    for value in ("maybe", 1, "false"):  # bool() of each is True
        with pytest.raises(ConfigError, match=rf"inference.cuda_graph={value!r}: expected true or false"):
            apply_inference_settings(dit, {"cuda_graph": value})
    assert dit.cuda_graph is False
    with composed(["head=mlp"], output_dir=tmp_path) as cfg:
        mlp = build_head(cfg)
    with pytest.raises(ConfigError, match=r"inference.dtype='bfloat16': the MLPHead has no inference_dtype"):
        apply_inference_settings(mlp, {"dtype": "bfloat16"})
    assert apply_inference_settings(mlp, {"dtype": None}) == {}  # nothing asked, nothing checked


def test_a_fast_path_switch_that_is_not_a_boolean_is_named(tmp_path) -> None:
    with (
        composed(["head=spline_dit", "inference.torch_compile=yes please"], output_dir=tmp_path) as cfg,
        pytest.raises(
            ConfigError,
            match=r"head.torch_compile \(inference.torch_compile\)='yes please': expected true or false",
        ),
    ):
        build_head(cfg)
