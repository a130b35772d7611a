"""The lockstep state's array helpers against per-episode brute force: the history rings, the per-episode
split of logged rows with their bounds, and the progress along the padded references."""

from __future__ import annotations

import numpy as np
import pytest

from dynfly.data.episode import Episode, instruction_features
from dynfly.sim.lockstep import (
    DIVERGING_STEPS,
    END_REASONS,
    RUNNING,
    ChunkState,
    PerEpisode,
    end_reasons,
    pad_references,
    progress_along,
)


def _episode(rng: np.random.Generator, length: int) -> Episode:
    reference = np.cumsum(rng.normal(size=(length, 3)), axis=0)
    return Episode(
        episode_id=f"e{length}",
        map_name="M",
        instruction="fly 12.5 m to the left",
        object_category="car",
        target_position=reference[-1],
        reference=reference,
        orientation=np.tile([0.0, 0.0, 0.0, 1.0], (length, 1)),
        image_index=np.arange(0, length, 5),
        extras={"target_box": 0},
    )


@pytest.mark.parametrize("history", [0, 1, 3])
def test_history_rings_read_as_right_aligned_buffers(history):
    rng = np.random.default_rng(history)
    episodes = [_episode(rng, 10) for _ in range(5)]
    text = [instruction_features(e.instruction, 8, 64) for e in episodes]
    state = ChunkState(episodes, text, history, resolution=2)
    pushed: list[list[tuple[np.ndarray, np.ndarray]]] = [[] for _ in episodes]
    for step in range(7):
        rows = np.flatnonzero(rng.random(len(episodes)) < 0.7)
        positions = rng.normal(size=(len(rows), 3))
        depth = rng.integers(0, 256, (len(rows), 5, 2, 2), dtype=np.uint8)
        state.push_history(rows, positions, depth)
        for i, r in enumerate(rows):
            pushed[r].append((positions[i], depth[i]))
        everyone = np.arange(len(episodes))
        past_pos, past_depth, past_count = state.history(everyone)
        assert past_pos.shape == (5, history, 3) and past_depth.shape == (5, history, 5, 2, 2), step
        for r in everyone:
            k = min(len(pushed[r]), history)
            assert past_count[r] == k
            want_pos = np.zeros((history, 3))
            want_depth = np.zeros((history, 5, 2, 2), np.uint8)
            for slot, (p, d) in zip(range(history - k, history), pushed[r][len(pushed[r]) - k :]):
                want_pos[slot], want_depth[slot] = p, d
            np.testing.assert_array_equal(past_pos[r], want_pos)
            np.testing.assert_array_equal(past_depth[r], want_depth)


def test_per_episode_split_and_bounds():
    rng = np.random.default_rng(0)
    gathered = PerEpisode(6)
    owners_all, rows_all = [], []
    for _ in range(4):
        owners = rng.choice([0, 1, 3, 4], size=int(rng.integers(1, 9)))  # episodes 2 and 5 get no rows
        rows = rng.normal(size=(len(owners), 3))
        gathered.add(owners, rows)
        owners_all.append(owners)
        rows_all.append(rows)
    owners, rows = np.concatenate(owners_all), np.concatenate(rows_all)
    parts, lo, hi = gathered.split_with_bounds()
    for e in range(6):
        np.testing.assert_array_equal(parts[e], rows[owners == e].reshape(-1, 3))
        if (owners == e).any():
            np.testing.assert_array_equal(lo[e], rows[owners == e].min(0))
            np.testing.assert_array_equal(hi[e], rows[owners == e].max(0))
        else:
            assert np.isposinf(lo[e]).all() and np.isneginf(hi[e]).all()
    assert all(np.array_equal(a, b) for a, b in zip(gathered.split(), parts, strict=True))
    empty, lo, hi = PerEpisode(2).split_with_bounds()
    assert [p.shape for p in empty] == [(0, 3), (0, 3)] and np.isposinf(lo).all() and np.isneginf(hi).all()


def test_progress_is_the_first_nearest_reference_point_from_the_progress_on():
    rng = np.random.default_rng(2)
    references = [np.cumsum(rng.normal(size=(n, 3)), axis=0) for n in [1, 2, 5, 40, 90, 300]]
    references[3][20:25] = references[3][20]  # a hover: equal points, the first one counts
    padded, lengths = pad_references(references)
    rows = np.array([0, 1, 2, 3, 3, 3, 4, 5, 5])
    progress = np.array([0, 1, 3, 0, 18, 39, 50, 0, 299])
    positions = np.stack([references[r][p] for r, p in zip(rows, progress, strict=True)])
    positions += rng.normal(size=positions.shape) * 3.0
    positions[3] = references[3][20] + 0.01  # nearest to the hover
    got = progress_along(padded, lengths, rows, progress, positions)
    for i, (r, p) in enumerate(zip(rows, progress, strict=True)):
        distances = np.linalg.norm(references[r][p:] - positions[i], axis=-1)
        assert got[i] == p + int(np.argmin(distances)), i
    assert got[3] == 20


def test_end_reasons_follow_their_priority() -> None:
    """A step can meet several ends at once: a collision outranks seeing the target (a crash beside the object
    is not a stop, so never a success), a stop outranks being stuck, and stuck outranks diverging."""
    hit = np.array([True, True, False, False, False, False])
    seen = np.array([True, False, True, False, False, False])
    moved = np.array([0.0, 1.0, 0.0, 0.0, 1.0, 1.0])
    growing = np.array([DIVERGING_STEPS] * 4 + [DIVERGING_STEPS, DIVERGING_STEPS - 1])
    reasons = [END_REASONS[r] if r != RUNNING else "running" for r in end_reasons(hit, seen, moved, growing)]
    assert reasons == ["collision", "collision", "stop", "stuck", "diverging", "running"]


def test_diverging_counts_consecutive_steps_away_from_the_target() -> None:
    """An episode ends as diverging after DIVERGING_STEPS steps in a row that each end farther from the target;
    one step closer resets the count, so a zig-zag (farther, closer, ...) flies on however long it lasts."""
    rng = np.random.default_rng(0)
    episodes = [_episode(rng, 10) for _ in range(2)]
    text = [instruction_features(e.instruction, 8, 64) for e in episodes]
    state = ChunkState(episodes, text, 0, resolution=2)
    rows = np.arange(2)
    away = (state.pos - state.targets) / np.linalg.norm(state.pos - state.targets, axis=1, keepdims=True)
    no = np.zeros(2, bool)
    for step in range(3 * DIVERGING_STEPS):
        before = state.pos.copy()
        # episode 0 steps 1 m away from its target every step; episode 1 alternates 1 m away and 0.5 m back
        state.pos[0] = before[0] + away[0]
        state.pos[1] = before[1] + (away[1] if step % 2 == 0 else -0.5 * away[1])
        state.end_step(rows, before, no, no)
        if step + 1 < DIVERGING_STEPS:
            assert state.reason[0] == RUNNING, step
        assert state.reason[1] == RUNNING, step  # never DIVERGING_STEPS growing steps in a row
        if step + 1 == DIVERGING_STEPS:
            assert END_REASONS[state.reason[0]] == "diverging"
            state.reason[0] = RUNNING  # keep flying it: the count goes on growing
    assert state.growing[0] == 3 * DIVERGING_STEPS and state.growing[1] <= 1
