"""End to end: training runs, writes its outputs, resumes, stops on non-finite values, and evaluates checkpoints."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from dynfly.evaluate import evaluate
from dynfly.train import train
from helpers import composed, run_module

PAPER_METRICS = {"NDTW", "SDTW", "NE", "SR", "OSR", "SPL", "SmoothMean", "SmoothVar", "TurnMean", "TurnVar"}


def _train(tmp_path: Path, *overrides: str) -> dict:
    with composed(["debug=fast", *overrides], output_dir=tmp_path) as cfg:
        return train(cfg)


@pytest.fixture(scope="module")
def base_run(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("base_dyn")
    return out, _train(out, "+experiment=base_dyn")


def test_base_dyn_fast_run_writes_metrics_checkpoint_and_plots(base_run) -> None:
    out, metrics = base_run
    written = json.loads((out / "metrics.json").read_text())
    assert written["status"] == "ok" and written["trained"] is True
    assert written["options"]["head"] == "spline_dit" and written["options"]["front_end"] == "longfly"
    assert written["open_loop"]["ADE"] > 0
    for split in ("test_seen", "unseen_map", "unseen_object", "test_unseen"):
        assert set(written["closed_loop"][split]["full"]) >= PAPER_METRICS
    assert 0.0 <= written["closed_loop"]["test_seen"]["full"]["SR"] <= 100.0
    assert list((out / "plots").glob("*.png"))
    ckpt = torch.load(metrics["checkpoint"], map_location="cpu", weights_only=False)
    assert ckpt["dynfly_config"]["head"]["_target_"].endswith("SplineDiTHead")
    assert (out / "csv" / "metrics.csv").is_file()


def test_training_without_a_logger_runs(tmp_path) -> None:
    """``logger=none`` stopped at the Trainer's start: the default callbacks' learning-rate monitor needs a logger."""
    metrics = _train(tmp_path, "logger=none", "closed_loop=false")
    assert metrics["trained"] is True and metrics["open_loop"]["ADE"] > 0
    assert not (tmp_path / "csv").exists()


def test_resume_continues_the_step_count(base_run, tmp_path) -> None:
    out, first = base_run
    last = out / "checkpoints" / "last.ckpt"
    resumed = _train(
        tmp_path, "+experiment=base_dyn", f"ckpt_path={last}", "trainer.max_epochs=2", "closed_loop=false"
    )
    assert resumed["global_step"] == 2 * first["global_step"] > 0


def _flown_modules(monkeypatch) -> list:
    """The modules ``closed_loop_policy`` is given (what the closed loop flies), recorded."""
    import dynfly.closed_loop

    flown: list = []
    real = dynfly.closed_loop.closed_loop_policy

    def recording(module, eval_cfg, device):
        flown.append(module)
        return real(module, eval_cfg, device)

    monkeypatch.setattr(dynfly.closed_loop, "closed_loop_policy", recording)
    return flown


def test_evaluate_rebuilds_the_model_from_the_checkpoint(base_run, tmp_path, monkeypatch) -> None:
    _, first = base_run
    flown = _flown_modules(monkeypatch)
    with composed(
        [
            f"ckpt_path={first['checkpoint']}",
            "eval.max_episodes=2",
            "eval.max_steps=8",
            "eval.splits=[test_seen]",
        ],
        config_name="eval",
        output_dir=tmp_path,
    ) as cfg:
        metrics = evaluate(cfg)
    assert set(metrics["closed_loop"]["test_seen"]["full"]) >= PAPER_METRICS
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written["global_step"] == first["global_step"] and written["inference"] == {}
    (module,) = flown  # the checkpoint's weights, every one of them, are what flew
    stored = torch.load(first["checkpoint"], map_location="cpu", weights_only=False)["state_dict"]
    flew = module.state_dict()
    assert set(flew) == set(stored) and all(torch.equal(flew[k].cpu(), stored[k]) for k in stored)


def test_evaluate_takes_the_samplers_inference_settings(base_run, tmp_path, monkeypatch) -> None:
    """``inference.dtype=bfloat16`` evaluates a float32 run's checkpoint with bf16 weights, and says so."""
    _, first = base_run
    flown = _flown_modules(monkeypatch)
    overrides = [f"ckpt_path={first['checkpoint']}", "eval.max_episodes=2", "eval.max_steps=8"]
    with composed(
        [*overrides, "eval.splits=[test_seen]", "inference.dtype=bfloat16"],
        config_name="eval",
        output_dir=tmp_path,
    ) as cfg:
        metrics = evaluate(cfg)
    assert metrics["inference"] == {"dtype": "bfloat16"}
    assert json.loads((tmp_path / "metrics.json").read_text())["inference"] == {"dtype": "bfloat16"}
    assert set(metrics["closed_loop"]["test_seen"]["full"]) >= PAPER_METRICS
    (module,) = flown
    assert module.head.inference_dtype == "bfloat16" and module.head.inference_net().dtype == torch.bfloat16


@pytest.mark.parametrize("head", ["fixed", "random"])
def test_parameter_free_heads_skip_training_and_still_evaluate(head: str, tmp_path) -> None:
    metrics = _train(tmp_path, f"head={head}")
    assert metrics["trained"] is False and metrics["global_step"] == 0
    assert "SR" in metrics["closed_loop"]["test_seen"]["full"]


def test_expert_policy_succeeds_where_fixed_motion_fails(tmp_path) -> None:
    expert = _train(tmp_path / "expert", "policy=expert", "eval.max_steps=200")
    fixed = _train(tmp_path / "fixed", "head=fixed", "eval.max_steps=200")
    flew, stayed = expert["closed_loop"]["test_seen"]["full"], fixed["closed_loop"]["test_seen"]["full"]
    # the expert flies its own reference path to the stop; a fixed plan reaches no target
    assert flew["SR"] == 100.0 and flew["NDTW"] > 99.9 and flew["NE"] < 1e-3
    assert stayed["SR"] == 0.0 and stayed["NE"] > 10.0


def test_a_seed_fixes_the_run(tmp_path) -> None:
    """The same seed trains the same weights and gives the same metrics; another seed, other weights."""
    runs = {
        name: _train(tmp_path / name, "head=mlp", f"seed={seed}", "closed_loop=false")
        for name, seed in (("a", 0), ("b", 0), ("c", 1))
    }
    weights = {
        name: torch.load(run["checkpoint"], map_location="cpu", weights_only=False)["state_dict"]
        for name, run in runs.items()
    }
    assert runs["a"]["open_loop"] == runs["b"]["open_loop"]
    assert all(torch.equal(weights["a"][k], weights["b"][k]) for k in weights["a"])
    assert not all(torch.equal(weights["a"][k], weights["c"][k]) for k in weights["a"])


def test_cli_runs_and_reports_the_table(tmp_path) -> None:
    result = run_module(
        "dynfly.train",
        "+experiment=mlp_head",
        "debug=fast",
        f"hydra.run.dir={tmp_path}",
        "eval.splits=[test_seen]",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert json.loads((tmp_path / "metrics.json").read_text())["options"]["head"] == "mlp"
    checkpoint = torch.load(next((tmp_path / "checkpoints").glob("*.ckpt")), weights_only=False)
    # the run's choices travel with its weights
    assert checkpoint["dynfly_config"]["options"]["head"] == "mlp"
    output = result.stdout + result.stderr
    assert "SR" in output
    # Lightning's messages once each, in Hydra's format, without its adverts
    assert output.count("GPU available:") == 1 and "INFO: " not in output and "Tip:" not in output


@pytest.mark.slow
def test_ddp_spawn_trains_two_processes_and_the_checkpoint_loads(tmp_path) -> None:
    result = run_module(
        "dynfly.train", "debug=fast", "trainer=ddp_spawn", "closed_loop=false", f"hydra.run.dir={tmp_path}"
    )
    assert result.returncode == 0, result.stderr[-3000:]
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    ckpt = torch.load(metrics["checkpoint"], map_location="cpu", weights_only=False)
    assert any(k.startswith("head.") for k in ckpt["state_dict"])
    with composed(
        [
            f"ckpt_path={metrics['checkpoint']}",
            "eval.max_episodes=1",
            "eval.max_steps=4",
            "eval.splits=[test_seen]",
        ],
        config_name="eval",
        output_dir=tmp_path / "eval",
    ) as cfg:
        assert "test_seen" in evaluate(cfg)["closed_loop"]


def test_evaluate_names_a_missing_or_foreign_checkpoint(tmp_path) -> None:
    from dynfly.evaluate import load_run_config

    with pytest.raises(FileNotFoundError, match=r"ckpt_path=.*no such checkpoint file"):
        load_run_config(tmp_path / "absent.ckpt")
    foreign = tmp_path / "foreign.ckpt"
    torch.save({"state_dict": {}}, foreign)
    with pytest.raises(ValueError, match=r"ckpt_path=.*no 'dynfly_config' entry"):
        load_run_config(foreign)


def test_lightning_messages_print_once_in_hydras_format_without_its_tips() -> None:
    """After the routing, Lightning's loggers have no console handlers of their own: a message reaches the root
    logger's handlers (Hydra's console and the run's log file) once, and its "Tip" adverts not at all."""
    import logging

    from lightning.pytorch.utilities import rank_zero_info

    from dynfly.train import LIGHTNING_LOGGERS, route_lightning_logs_through_hydra

    route_lightning_logs_through_hydra()
    route_lightning_logs_through_hydra()  # idempotent: train() and evaluate() may both run in one process
    seen: list[str] = []
    handler = logging.Handler(logging.INFO)
    handler.emit = lambda record: seen.append(record.getMessage())
    root = logging.getLogger()
    root.addHandler(handler)
    try:
        rank_zero_info("Seed set to 0")
        rank_zero_info("💡 Tip: install something")
    finally:
        root.removeHandler(handler)
    assert seen == ["Seed set to 0"]
    assert all(not logging.getLogger(name).handlers for name in LIGHTNING_LOGGERS)


class _FakeTrainer:
    """A Trainer stand-in whose ``fit`` moves the weights on (the last epoch, after the best one) and whose
    checkpoint callback names ``best`` and ``last`` checkpoint files."""

    def __init__(self, best: str, last: str) -> None:
        from types import SimpleNamespace

        self.checkpoint_callback = SimpleNamespace(best_model_path=best, last_model_path=last)
        self.fitted: list[tuple] = []

    def fit(self, module, datamodule=None, ckpt_path=None) -> None:
        self.fitted.append((datamodule, ckpt_path))
        with torch.no_grad():
            for p in module.parameters():
                p.add_(1.0)


def test_fit_leaves_the_best_checkpoints_weights_in_the_module(tmp_path: Path) -> None:
    """Without loading the best checkpoint back after the fit, the closed-loop test flew the last epoch's weights
    while metrics.json and the log named the best checkpoint."""
    from dynfly.front_ends.precomputed import PrecomputedFrontEnd
    from dynfly.heads import MLPHead
    from dynfly.module import MotionModule
    from dynfly.train import _fit

    torch.manual_seed(0)
    module = MotionModule(PrecomputedFrontEnd(8), MLPHead(8, 7, hidden_dim=8))
    best = {k: torch.randn_like(v) for k, v in module.state_dict().items()}
    last = {k: torch.randn_like(v) for k, v in module.state_dict().items()}
    torch.save({"state_dict": best}, tmp_path / "best.ckpt")
    torch.save({"state_dict": last}, tmp_path / "last.ckpt")
    trainer = _FakeTrainer(str(tmp_path / "best.ckpt"), str(tmp_path / "last.ckpt"))

    checkpoint = _fit(trainer, module, "the datamodule", "resume.ckpt")  # type: ignore[arg-type]
    assert trainer.fitted == [("the datamodule", "resume.ckpt")]
    assert checkpoint == str(tmp_path / "best.ckpt")
    state = module.state_dict()
    assert set(state) == set(best) and all(torch.equal(state[k], best[k]) for k in best)
