"""The repository's example plugin (``plugins/bezier_head``, option ``head=bezier``) trains, evaluates and sweeps
through dynfly's own entry points, with no edit to ``src/`` or ``conf/`` (subprocesses from the repo root)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

REPO_ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.slow


def run(*args: str, timeout: int = 900) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k != "DYNFLY_PLUGIN_PATH"}
    done = subprocess.run(
        [sys.executable, "-m", *args], cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=timeout
    )
    assert done.returncode == 0, f"{' '.join(args)} failed:\n{done.stdout[-3000:]}\n{done.stderr[-5000:]}"
    return done


def test_bezier_plugin_trains_and_evaluates_like_a_built_in(tmp_path: Path) -> None:
    run_dir = tmp_path / "run"
    run("dynfly.train", "+experiment=base_dyn", "debug=fast", "head=bezier", f"hydra.run.dir={run_dir}")
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["status"] == "ok" and metrics["trained"] is True and metrics["global_step"] > 0
    assert metrics["options"]["head"] == "bezier" and metrics["options"]["front_end"] == "longfly"
    assert metrics["open_loop"]["ADE"] > 0
    assert {"SR", "NDTW", "SmoothMean"} <= set(metrics["closed_loop"]["test_seen"]["full"])
    checkpoint = torch.load(metrics["checkpoint"], map_location="cpu", weights_only=False)
    assert checkpoint["dynfly_config"]["head"]["_target_"] == "bezier_head.BezierHead"
    assert checkpoint["dynfly_config"]["head"]["n_ctrl"] == 6
    assert any(key.startswith("head.net.") for key in checkpoint["state_dict"])

    eval_dir = tmp_path / "eval"
    run(
        "dynfly.evaluate",
        f"ckpt_path={metrics['checkpoint']}",
        "eval.max_episodes=2",
        "eval.max_steps=8",
        "eval.splits=[test_seen]",
        f"hydra.run.dir={eval_dir}",
    )
    evaluated = json.loads((eval_dir / "metrics.json").read_text())
    assert evaluated["global_step"] == metrics["global_step"]
    assert "SR" in evaluated["closed_loop"]["test_seen"]["full"]


def test_bezier_plugin_appears_in_a_two_option_multirun_with_joblib_workers(tmp_path: Path) -> None:
    sweep_dir = tmp_path / "sweep"
    run(
        "dynfly.train",
        "-m",
        "head=mlp,bezier",
        "debug=fast",
        "closed_loop=false",
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        f"hydra.sweep.dir={sweep_dir}",
    )
    jobs = {}
    for job in sorted(p for p in sweep_dir.iterdir() if p.is_dir()):
        overrides = yaml.safe_load((job / ".hydra" / "overrides.yaml").read_text())
        metrics = json.loads((job / "metrics.json").read_text())
        jobs[metrics["options"]["head"]] = (overrides, metrics)
    assert sorted(jobs) == ["bezier", "mlp"]
    assert "head=bezier" in jobs["bezier"][0]
    for overrides, metrics in jobs.values():
        assert metrics["status"] == "ok" and metrics["trained"] is True and metrics["global_step"] > 0
        assert "debug=fast" in overrides
