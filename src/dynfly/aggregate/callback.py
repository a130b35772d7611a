"""The Hydra callback that aggregates a multirun when it ends."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from dynfly.aggregate.jobs import find_jobs
from dynfly.aggregate.overrides import expected_jobs
from dynfly.aggregate.run import aggregate, load_multirun, print_aggregate

log = logging.getLogger(__name__)


class AggregateCallback(Callback):
    """Hydra callback: aggregate the sweep when a multirun ends, so every sweep ends with its table printed.

    Enable it in a sweep file with ``hydra.callbacks.aggregate._target_: dynfly.aggregate.AggregateCallback``.
    ``sweep_dir`` aggregates another folder (reruns set it to the sweep they complete). Errors are logged, never
    raised, so a broken table cannot hide the jobs' own results.
    """

    def __init__(self, sweep_dir: str | None = None, figure: bool = True) -> None:
        self.sweep_dir = sweep_dir
        self.figure = figure

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        self._run(self.sweep_dir or config.hydra.sweep.dir)

    def on_job_end(self, config: DictConfig, job_return: Any, **kwargs: Any) -> None:
        """Hydra skips ``on_multirun_end`` when any job failed, so the sweep's last job aggregates then."""
        from hydra.types import RunMode

        hydra_cfg = config.get("hydra")
        if hydra_cfg is None or hydra_cfg.get("mode") != RunMode.MULTIRUN:
            return
        sweep_dir = Path(str(hydra_cfg.sweep.dir))
        if not (sweep_dir / "multirun.yaml").exists():
            return
        expected = expected_jobs(load_multirun(sweep_dir))
        if expected is None or int(hydra_cfg.job.num) != len(expected) - 1:
            return
        done = {j.overrides for j in find_jobs(sweep_dir) if j.ok}
        if any(o not in done for o in expected):
            self._run(self.sweep_dir or sweep_dir)

    def _run(self, target: str | Path) -> None:
        try:
            print_aggregate(aggregate(target, figure=self.figure))
        except Exception:
            log.exception(
                "aggregating the sweep in %s failed; run `python -m dynfly.aggregate %s`", target, target
            )
