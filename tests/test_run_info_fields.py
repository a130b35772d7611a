"""What a run's ``metrics.json`` holds: valid JSON whatever the values (NaN / Inf as null), and the fields that
tell runs apart (seed, checkpoint, git revision)."""

from __future__ import annotations

import json
from pathlib import Path

from dynfly.run_info import write_metrics


def _strict_json(text: str) -> dict:
    """``text`` read as JSON proper: ``NaN`` / ``Infinity`` (Python's extension) raise."""

    def refuse(constant: str) -> None:
        raise ValueError(f"{constant} is not JSON")

    return json.loads(text, parse_constant=refuse)


def test_infinite_and_nan_values_are_written_as_null(tmp_path: Path) -> None:
    """Only NaN became null: an infinite value was written as ``Infinity``, which no JSON reader but Python's
    accepts, so the aggregation's metrics.json (and jq, pandas) refused the whole file."""
    path = write_metrics(
        tmp_path / "metrics.json",
        up=float("inf"),
        down=float("-inf"),
        nan=float("nan"),
        nested={"NE": [1.5, float("inf")]},
    )
    assert _strict_json(path.read_text()) == {
        "up": None,
        "down": None,
        "nan": None,
        "nested": {"NE": [1.5, None]},
    }


def test_evaluate_records_the_seed_checkpoint_and_revision(tmp_path: Path) -> None:
    """An evaluation's metrics.json lost its ``seed``: the aggregation could not tell the seeds of an evaluation
    sweep apart."""
    from component.ckpt_factory import make_checkpoint
    from dynfly.evaluate import evaluate
    from dynfly.run_info import git_revision
    from helpers import composed

    ckpt = make_checkpoint(tmp_path / "fast.ckpt", ["debug=fast", "head=mlp"])[0]
    overrides = [
        f"ckpt_path={ckpt}",
        "seed=3",
        "eval.splits=[test_seen]",
        "eval.max_episodes=1",
        "eval.max_steps=2",
        "eval.plot_episodes=0",
        "eval.device=cpu",
    ]
    out = tmp_path / "run"
    with composed(overrides, config_name="eval", output_dir=out) as cfg:
        evaluate(cfg)
    written = _strict_json((out / "metrics.json").read_text())
    assert written["seed"] == 3 == cfg.seed
    assert written["ckpt_path"] == str(ckpt)
    assert written["git_revision"] == git_revision()  # None outside a git work tree, but recorded
    assert written["status"] == "ok" and written["task_name"] == "evaluate"
