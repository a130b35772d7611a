"""Metric values on cases the other metric tests leave out: DTW of paths that are not 3-D, SPL of a successful
shortcut, success at exactly the success radius, and FDE where the largest error is not the last."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from test_metrics_dtw import brute_force_dtw

from dynfly.metrics.dtw import BACKENDS, dtw, dtw_batch
from dynfly.metrics.navigation import episode_success, navigation_values
from dynfly.metrics.open_loop import OpenLoopError
from dynfly.types import EpisodeLog


def _log(reference: np.ndarray, flown: np.ndarray, target: np.ndarray, stopped: bool = True) -> EpisodeLog:
    return EpisodeLog(
        episode_id="ep",
        split="test_seen",
        difficulty="easy",
        reference=reference,
        target_position=target,
        flown=flown,
        commanded=flown[1:],
        stopped=stopped,
        end_reason="stop" if stopped else "step_limit",
        steps=len(flown),
    )


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("dim", [1, 2, 4])
def test_dtw_of_paths_that_are_not_three_dimensional_matches_brute_force(backend: str, dim: int) -> None:
    """Paths of dimension other than 3 (the general distance loop of the compiled kernel) give the exact
    summed-Euclidean DTW, single pairs and padded batches alike."""
    rng = np.random.default_rng(dim)
    a = rng.normal(size=(3, 9, dim)) * 4
    b = rng.normal(size=(3, 6, dim)) * 4
    len_a, len_b = np.array([9, 4, 2]), np.array([6, 6, 3])
    for p in range(3):
        want = brute_force_dtw(a[p, : len_a[p]], b[p, : len_b[p]])
        assert dtw(a[p, : len_a[p]], b[p, : len_b[p]], backend=backend) == pytest.approx(want, rel=1e-12)
    want = [brute_force_dtw(a[p, : len_a[p]], b[p, : len_b[p]]) for p in range(3)]
    np.testing.assert_allclose(dtw_batch(a, b, len_a, len_b, backend=backend), want, rtol=1e-12)
    # a hand case in 2-D: (0,0),(3,4) against (0,0),(0,0),(3,4) costs 0 (the repeat aligns with the start)
    assert (
        dtw(
            np.array([[0.0, 0.0], [3.0, 4.0]]),
            np.array([[0.0, 0.0], [0.0, 0.0], [3.0, 4.0]]),
            backend=backend,
        )
        == 0.0
    )
    assert dtw(np.array([[0.0, 0.0]]), np.array([[3.0, 4.0], [0.0, 0.0]]), backend=backend) == pytest.approx(
        5.0
    )


def test_spl_of_a_successful_shortcut_is_full_not_above_100() -> None:
    """SPL = L_gt / max(L_gt, L_pred): a success flown along a path shorter than L_gt (the reference length less
    the success radius) scores exactly 100, never more."""
    leg = np.arange(0.0, 51.0)
    # an L-shaped reference: 50 m north, then 50 m east (100 m); the target sits at its end
    reference = np.concatenate(
        [np.stack([leg, 0 * leg, 0 * leg], 1), np.stack([0 * leg[1:] + 50.0, leg[1:], 0 * leg[1:]], 1)]
    )
    target = np.array([50.0, 50.0, 0.0])
    # the diagonal shortcut, stopping 5 m before the target: 70.7 - 5 = 65.7 m < L_gt = 100 - 20 = 80 m
    s = np.linspace(0.0, 1.0, 60)[:, None] * (1.0 - 5.0 / math.hypot(50.0, 50.0))
    flown = s * target[None]
    values = navigation_values([_log(reference, flown, target)])
    assert values["SR"][0] == 100.0
    assert values["SPL"][0] == pytest.approx(100.0)
    # a longer success is scored against the flown length: L_gt / L_pred
    detour = np.concatenate([reference, target[None] + np.array([[0.0, 0.0, -30.0], [0.0, 0.0, -10.0]])])
    l_pred = 100.0 + 30.0 + 20.0
    assert navigation_values([_log(reference, detour, target)])["SPL"][0] == pytest.approx(
        100.0 * 80.0 / l_pred
    )


def test_a_stop_exactly_at_the_success_radius_is_a_success() -> None:
    """Success is ``distance <= success_radius`` (as OSR's): a stop exactly 20 m from the target counts for SR,
    SPL and SDTW."""
    reference = np.stack([np.arange(0.0, 101.0), np.zeros(101), np.zeros(101)], 1)
    target = np.array([100.0, 0.0, 0.0])
    flown = reference[:81]  # stops at x = 80: exactly 20 m short
    log = _log(reference, flown, target)
    assert episode_success(log, success_radius=20.0)
    values = navigation_values([log], success_radius=20.0)
    assert values["SR"][0] == 100.0 and values["OSR"][0] == 100.0
    assert values["SPL"][0] == pytest.approx(100.0)  # L_gt = 80 = L_pred
    assert values["SDTW"][0] == pytest.approx(values["NDTW"][0]) and values["SDTW"][0] > 0
    assert not episode_success(log, success_radius=19.999)


def test_fde_is_the_error_of_the_last_waypoint_not_the_largest() -> None:
    """FDE is the error at the final waypoint, even where an earlier waypoint is further off; ADE the mean over
    waypoints; both averaged over the samples."""
    expert = torch.zeros(2, 4, 3)
    predicted = torch.zeros(2, 4, 3)
    predicted[0, :, 1] = torch.tensor([0.0, 3.0, 4.0, 1.0])  # errors 0, 3, 4, 1: ADE 2, FDE 1
    predicted[1, :, 2] = torch.tensor([2.0, 2.0, 0.0, 0.0])  # errors 2, 2, 0, 0: ADE 1, FDE 0
    metric = OpenLoopError()
    metric.update(predicted, expert)
    got = metric.compute()
    assert float(got["ADE"]) == pytest.approx(1.5)
    assert float(got["FDE"]) == pytest.approx(0.5)
