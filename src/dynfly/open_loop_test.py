"""The open-loop test, where a data source has no closed-loop world (OpenUAV without its simulator, precomputed
features): the policy's waypoints against the expert's on every sample of each evaluation split.

Per split, and for ``test_unseen`` (the union of the unseen splits tested, as the closed-loop report pools them):
``n`` (samples), ``ADE`` / ``FDE`` (metres, :class:`~dynfly.metrics.open_loop.OpenLoopError`) and the predicted
plans' smoothness and turning (:class:`~dynfly.metrics.quality.TrajectoryQuality`), all in the body frame of each
sample. ``train`` and ``evaluate`` run it instead of the closed loop on such sources and record it in
``metrics.json`` as ``open_loop_test``; a split the source does not have is skipped with a warning.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

from dynfly.data import schema
from dynfly.errors import ConfigError
from dynfly.metrics.names import UNSEEN_SPLITS
from dynfly.metrics.open_loop import OpenLoopError
from dynfly.metrics.quality import TrajectoryQuality
from dynfly.types import Policy

log = logging.getLogger(__name__)


def open_loop_test(policy: Policy, datamodule, splits: Sequence[str]) -> dict[str, dict[str, float]]:
    """``{split: {"n", "ADE", "FDE", "SmoothMean", ...}}`` of ``policy`` (batch -> waypoints ``[B, T, 3]``, body
    frame, on the CPU) over each of ``splits`` of ``datamodule`` (a :class:`~dynfly.data.datamodule.DynflyDataModule`),
    and ``test_unseen`` over the samples of the unseen splits tested (as the closed-loop report pools them)."""
    results: dict[str, dict[str, float]] = {}
    unseen = OpenLoopError(), TrajectoryQuality()  # test_unseen: every sample of the unseen splits
    for split in splits:
        try:
            loader = datamodule.eval_dataloader(split)
        except ConfigError as exc:  # not exported / not in the split files, or empty
            log.warning("open-loop test: split %s skipped: %s", split, exc)
            continue
        metrics = [(OpenLoopError(), TrajectoryQuality())] + ([unseen] if split in UNSEEN_SPLITS else [])
        for batch in loader:
            predicted = policy(batch)
            expert = batch[schema.WAYPOINTS].float()
            for error, quality in metrics:
                error.update(predicted, expert)
                quality.update(predicted)
        results[split] = _values(split, *metrics[0])
    if any(split in results for split in UNSEEN_SPLITS) and "test_unseen" not in results:
        results["test_unseen"] = _values("test_unseen", *unseen)
    return results


def _values(split: str, error: OpenLoopError, quality: TrajectoryQuality) -> dict[str, float]:
    """``{"n": samples, metric: value}`` of one split's metrics, logged."""
    samples = int(error.episodes)
    values = {name: float(v) for name, v in {**error.compute(), **quality.compute()}.items()}
    log.info(
        "open-loop test %s (%d samples): %s",
        split,
        samples,
        ", ".join(f"{k} {v:.3f}" for k, v in values.items()),
    )
    return {"n": samples, **values}


def open_loop_test_without_world(policy, datamodule, eval_cfg) -> dict[str, dict[str, float]]:
    """:func:`open_loop_test` over ``eval.splits`` where the data source has no closed-loop world and a model
    flies (``policy`` not None); ``{}`` otherwise."""
    if policy is None or datamodule.source.world() is not None:
        return {}
    return open_loop_test(policy, datamodule, list(eval_cfg.splits))
