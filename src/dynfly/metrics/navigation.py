"""OpenUAV / TravelUAV navigation metrics of closed-loop episodes: SR, OSR, NE, SPL, NDTW, SDTW.

Definitions (every position in the world frame, NED metres; distances are full 3-D):

- success: the stop signal fired and the last flown position is within ``success_radius`` of the target object;
- SR: success; OSR: any COMMANDED waypoint came within ``success_radius`` of the target object;
- NE: distance from the last flown position to the LAST point of the reference path (metres);
- SPL (TravelUAV's, success only): ``L_gt = path_length(reference) - success_radius``,
  ``L_pred = path_length(flown)``, ``SPL = max(L_gt / max(L_gt, L_pred), 0)``; 0 for failures and when
  ``max(L_gt, L_pred) <= 0``;
- NDTW: ``exp(-DTW(flown, reference) / (eta * |G|))`` with the exact summed-Euclidean DTW, ``|G|`` the number of
  reference points and the flown positions without consecutive duplicates; SDTW = success * NDTW.

Per-episode values are already in reporting units: percent (0..100) for all but NE (metres), so the mean over
episodes is the reported number.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dynfly.errors import ConfigError
from dynfly.metrics.dtw import dtw_ragged
from dynfly.metrics.episode_mean import EpisodeMean
from dynfly.metrics.names import NAVIGATION_METRICS
from dynfly.metrics.paths import as_points, dedupe_consecutive, path_length
from dynfly.types import EpisodeLog


def _checked(log: EpisodeLog) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``reference`` [G,3], ``flown`` [N,3], ``commanded`` [M,3] (M may be 0) and ``target_position`` [3]."""
    where = f"EpisodeLog {log.episode_id!r}"
    reference = as_points(log.reference, f"{where}: reference")
    flown = as_points(log.flown, f"{where}: flown")
    commanded = as_points(log.commanded, f"{where}: commanded", allow_empty=True)
    target = np.asarray(log.target_position, dtype=np.float64).reshape(-1)
    if target.shape != (3,) or not np.all(np.isfinite(target)):
        raise ValueError(f"{where}: target_position must be 3 finite numbers, got {log.target_position!r}")
    return reference, flown, commanded, target


def episode_success(log: EpisodeLog, success_radius: float = 20.0) -> bool:
    """Stopped and the last flown position is within ``success_radius`` metres (3-D) of the target object."""
    _, flown, _, target = _checked(log)
    return _stopped_within(log, flown, target, success_radius)


def _stopped_within(log: EpisodeLog, flown: np.ndarray, target: np.ndarray, success_radius: float) -> bool:
    """SR's rule on checked arrays: the stop fired with the last of ``flown`` [N, 3] within the radius of ``target``."""
    return bool(log.stopped) and float(np.linalg.norm(flown[-1] - target)) <= success_radius


def navigation_values(
    logs: Sequence[EpisodeLog], eta: float = 3.0, success_radius: float = 20.0
) -> dict[str, np.ndarray]:
    """Per-episode navigation metrics of ``logs`` -> ``{metric: [E] float64}`` for every name in
    :data:`~dynfly.metrics.names.NAVIGATION_METRICS` (percent, NE in metres). DTW runs batched over the episodes.
    """
    if eta <= 0:
        raise ConfigError(f"eval.ndtw_eta must be > 0, got {eta}")
    if success_radius <= 0:
        raise ConfigError(f"eval.success_radius must be > 0, got {success_radius}")
    n = len(logs)
    out = {name: np.zeros(n) for name in NAVIGATION_METRICS}
    if n == 0:
        return out
    references, flowns = [], []
    for e, log in enumerate(logs):
        reference, flown, commanded, target = _checked(log)
        success = _stopped_within(log, flown, target, success_radius)
        oracle = (
            len(commanded) > 0 and float(np.linalg.norm(commanded - target, axis=1).min()) <= success_radius
        )
        out["SR"][e] = 100.0 * success
        out["OSR"][e] = 100.0 * oracle
        out["NE"][e] = float(np.linalg.norm(flown[-1] - reference[-1]))
        if success:
            l_gt = path_length(reference) - success_radius
            denominator = max(l_gt, path_length(flown))
            out["SPL"][e] = 100.0 * max(l_gt / denominator, 0.0) if denominator > 0 else 0.0
        references.append(reference)
        flowns.append(dedupe_consecutive(flown))
    distances = dtw_ragged(flowns, references)
    g = np.array([len(r) for r in references], dtype=np.float64)
    out["NDTW"] = 100.0 * np.exp(-distances / (eta * g))
    out["SDTW"] = out["NDTW"] * (out["SR"] / 100.0)
    return out


class NavigationMetrics(EpisodeMean):
    """Mean SR, OSR, NE, SPL, NDTW, SDTW over the episodes passed to :meth:`update`.

    States are per-metric sums and an episode count (``dist_reduce_fx="sum"``), so the result over several
    processes equals the result over all their episodes. ``compute`` returns ``{metric: scalar tensor}`` in
    percent (NE in metres); with no episodes every value is NaN.
    """

    higher_is_better = None

    def __init__(self, eta: float = 3.0, success_radius: float = 20.0, **kwargs) -> None:
        super().__init__(NAVIGATION_METRICS, **kwargs)
        if eta <= 0:
            raise ValueError(f"eta must be > 0, got {eta}")
        self.eta = float(eta)
        self.success_radius = float(success_radius)

    def update(self, logs: Sequence[EpisodeLog]) -> None:
        values = navigation_values(logs, self.eta, self.success_radius)
        self.accumulate({name: float(values[name].sum()) for name in NAVIGATION_METRICS}, len(logs))
