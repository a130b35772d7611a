"""The open-loop test, where a data source has no closed-loop world (OpenUAV without its simulator, precomputed
features): the policy's waypoints against the expert's on every sample of each evaluation split.

Per split: ``n`` (samples), ``ADE`` / ``FDE`` (metres, :class:`~dynfly.metrics.open_loop.OpenLoopError`) and the
predicted plans' smoothness and turning (:class:`~dynfly.metrics.quality.TrajectoryQuality`), all in the body frame
of each sample. ``train`` and ``evaluate`` run it instead of the closed loop on such sources and record it in
``metrics.json`` as ``open_loop_test``; a split the source does not have is skipped with a warning.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

from dynfly.data import schema
from dynfly.errors import ConfigError
from dynfly.metrics.open_loop import OpenLoopError
from dynfly.metrics.quality import TrajectoryQuality
from dynfly.types import Policy

log = logging.getLogger(__name__)


def open_loop_test(policy: Policy, datamodule, splits: Sequence[str]) -> dict[str, dict[str, float]]:
    """``{split: {"n", "ADE", "FDE", "SmoothMean", ...}}`` of ``policy`` (batch -> waypoints ``[B, T, 3]``, body
    frame, on the CPU) over each of ``splits`` of ``datamodule`` (a :class:`~dynfly.data.datamodule.DynflyDataModule`)."""
    results: dict[str, dict[str, float]] = {}
    for split in splits:
        try:
            loader = datamodule.eval_dataloader(split)
        except ConfigError as exc:  # not exported / not in the split files, or empty
            log.warning("open-loop test: split %s skipped: %s", split, exc)
            continue
        error, quality = OpenLoopError(), TrajectoryQuality()
        for batch in loader:
            predicted = policy(batch)
            error.update(predicted, batch[schema.WAYPOINTS].float())
            quality.update(predicted)
        samples = int(error.episodes)
        values = {name: float(v) for name, v in {**error.compute(), **quality.compute()}.items()}
        results[split] = {"n": samples, **values}
        log.info(
            "open-loop test %s (%d samples): %s",
            split,
            samples,
            ", ".join(f"{k} {v:.3f}" for k, v in values.items()),
        )
    return results


def open_loop_test_without_world(policy, datamodule, eval_cfg) -> dict[str, dict[str, float]]:
    """:func:`open_loop_test` over ``eval.splits`` where the data source has no closed-loop world and a model
    flies (``policy`` not None); ``{}`` otherwise."""
    if policy is None or datamodule.source.world() is not None:
        return {}
    return open_loop_test(policy, datamodule, list(eval_cfg.splits))
