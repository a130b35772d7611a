"""The state of a chunk of episodes flown in lockstep, as arrays over its episodes, and the array helpers the
closed loop steps it with: progress along the references, expert waypoints, end reasons (world NED metres)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dynfly.compiled import njit_cached
from dynfly.data import schema
from dynfly.data.episode import Episode
from dynfly.geometry import quat_to_yaw, yaw_to_quat

END_REASONS = ("stop", "collision", "stuck", "diverging", "step_limit")
RUNNING = -1  # end-reason code of an episode still flying; others index END_REASONS
STUCK_DISTANCE = 0.1  # metres moved in one step below which the drone is stuck
DIVERGING_STEPS = 10  # consecutive steps of growing distance to the target


class ChunkState:
    """The lockstep state of n episodes, arrays over the episodes (world NED metres, radians).

    pos ``[n, 3]`` / yaw ``[n]``: the current poses, starting at each reference's first point and heading;
    instruction_ids ``[n, L]`` / instruction_numbers(_mask) ``[n, K]``: the instructions' features (``text``,
    from :func:`~dynfly.data.episode.instruction_features`); reference ``[n, 3, Lmax]``: the references as
    coordinate rows, padded with their last point (true lengths ``reference_len``); progress ``[n]``: the
    reference index reached; past_pos ``[n, history, 3]`` / past_depth ``[n, history, V, R, R]`` uint8: ring
    buffers of the observed positions and depth views, the k-th pushed one (k = 0, 1, ...) in entry ``k %
    history`` (read in order by :meth:`history`), ``pushes [n]`` of them so far; log_carry ``[n]``: metres flown
    since the last logged point of the flown path (:func:`~dynfly.sim.uav.fly`); reason ``[n]``:
    :data:`RUNNING` or an index into :data:`END_REASONS`."""

    def __init__(
        self,
        episodes: Sequence[Episode],
        text: Sequence[tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]],
        history: int,
        resolution: int,
    ) -> None:
        n = len(episodes)
        self.pos = np.stack([e.reference[0] for e in episodes]).astype(np.float64)
        self.yaw = np.asarray(quat_to_yaw(np.stack([e.orientation[0] for e in episodes])), np.float64)
        self.targets = np.stack([e.target_position for e in episodes]).astype(np.float64)
        self.target_box = np.array([int(e.extras["target_box"]) for e in episodes])
        self.start_pos, self.start_quat = self.pos.copy(), yaw_to_quat(self.yaw)  # odometry origin: take-off
        self.reference, self.reference_len = pad_references([e.reference for e in episodes])
        self.instruction_ids = np.stack([ids for ids, _ in text])
        self.instruction_numbers = np.stack([values for _, (values, _) in text])
        self.instruction_numbers_mask = np.stack([mask for _, (_, mask) in text])
        self.map_names = list(dict.fromkeys(e.map_name for e in episodes))
        self.map_index = np.array([self.map_names.index(e.map_name) for e in episodes])
        self.progress = np.zeros(n, np.int64)
        self.past_pos = np.zeros((n, history, 3))
        self.past_depth = np.zeros((n, history, len(schema.VIEWS), resolution, resolution), np.uint8)
        self.pushes = np.zeros(n, np.int64)
        self.log_carry = np.zeros(n)
        self.reason = np.full(n, RUNNING, np.int64)
        self.steps = np.zeros(n, np.int64)
        self.growing = np.zeros(n, np.int64)
        self.last_dist = np.linalg.norm(self.pos - self.targets, axis=1)
        self.collided_with = np.full(n, -1, np.int64)

    def map_groups(self, rows: np.ndarray) -> list[tuple[str, np.ndarray]]:
        """``(map name, local)`` for each map among the episodes ``rows``: ``local`` indexes ``rows``."""
        maps = self.map_index[rows]
        groups = [(name, np.flatnonzero(maps == m)) for m, name in enumerate(self.map_names)]
        return [(name, local) for name, local in groups if len(local)]

    def push_history(self, rows: np.ndarray, positions: np.ndarray, depth_u8: np.ndarray) -> None:
        """Records the observed positions ``[b, 3]`` and uint8 depth views ``[b, V, R, R]`` of the episodes
        ``rows`` in their history rings, over the oldest entry when full."""
        history = self.past_pos.shape[1]
        if history == 0:
            return
        entry = self.pushes[rows] % history
        self.past_pos[rows, entry] = positions
        self.past_depth[rows, entry] = depth_u8
        self.pushes[rows] += 1

    def history(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(past_pos [b, history, 3], past_depth_u8 [b, history, V, R, R], past_count [b])`` of the episodes
        ``rows``: new arrays of their ``past_count`` most recent entries, oldest first and right-aligned
        (zeros before them), as :func:`~dynfly.data.episode.make_observations` takes them."""
        history = self.past_pos.shape[1]
        entries = (self.pushes[rows, None] + np.arange(history)) % max(history, 1)  # [b, history]
        past_rows = rows[:, None]
        return (
            self.past_pos[past_rows, entries],
            self.past_depth[past_rows, entries],
            np.minimum(self.pushes[rows], history),
        )

    def end_step(self, rows: np.ndarray, before: np.ndarray, hit: np.ndarray, seen: np.ndarray) -> None:
        """Counts the step just flown by the episodes ``rows`` (from positions ``before [b, 3]``; ``hit`` /
        ``seen [b]``: collided, target in view) and ends those that stop, collide, are stuck or diverge."""
        moved = np.linalg.norm(self.pos[rows] - before, axis=1)
        self.steps[rows] += 1
        dist = np.linalg.norm(self.pos[rows] - self.targets[rows], axis=1)
        self.growing[rows] = np.where(dist > self.last_dist[rows], self.growing[rows] + 1, 0)
        self.last_dist[rows] = dist
        self.reason[rows] = end_reasons(hit, seen, moved, self.growing[rows])


class PerEpisode:
    """``[m, 3]`` rows of n episodes gathered step by step, split per episode in the order they were added."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.owners: list[np.ndarray] = []
        self.rows: list[np.ndarray] = []

    def add(self, owners: np.ndarray, rows: np.ndarray) -> None:
        """Adds ``rows [m, 3]``, row i belonging to episode ``owners[i]``."""
        self.owners.append(owners)
        self.rows.append(rows)

    def split(self) -> list[np.ndarray]:
        """One ``[m_e, 3]`` array per episode (``[0, 3]`` for one without rows)."""
        return self._ordered()[0]

    def split_with_bounds(self) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
        """:meth:`split`, and the smallest / largest coordinates ``[n, 3]`` of each episode's rows (+inf / -inf
        for one without rows)."""
        parts, ordered, firsts, filled = self._ordered()
        lo, hi = np.full((self.n, 3), np.inf), np.full((self.n, 3), -np.inf)
        if len(ordered):
            lo[filled], hi[filled] = (
                np.minimum.reduceat(ordered, firsts),
                np.maximum.reduceat(ordered, firsts),
            )
        return parts, lo, hi

    def _ordered(self) -> tuple[list[np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
        """``(parts, ordered [m, 3], firsts, filled [n])``: the rows of each episode (views of ``ordered``, the
        rows episode by episode), where the rows of the episodes that have any start, and which do."""
        if not self.rows:
            return (
                [np.zeros((0, 3)) for _ in range(self.n)],
                np.zeros((0, 3)),
                np.zeros(0, np.int64),
                np.zeros(self.n, bool),
            )
        owners, rows = np.concatenate(self.owners), np.concatenate(self.rows)
        ordered = rows[np.argsort(owners, kind="stable")]
        counts = np.bincount(owners, minlength=self.n)
        ends = np.cumsum(counts)
        starts = ends - counts
        parts = [ordered[a:b] for a, b in zip(starts.tolist(), ends.tolist(), strict=True)]
        filled = counts > 0
        return parts, ordered, starts[filled], filled


def pad_references(references: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """``(float64 [n, 3, Lmax], lengths [n])``: the ``[L_e, 3]`` references as coordinate rows (x, y, z), each
    padded with its last point."""
    lengths = np.array([len(r) for r in references])
    padded = np.empty((len(references), 3, lengths.max()))
    for e, ref in enumerate(references):
        padded[e, :, : len(ref)], padded[e, :, len(ref) :] = ref.T, ref[-1][:, None]
    return padded, lengths


def progress_along(
    reference: np.ndarray, lengths: np.ndarray, rows: np.ndarray, progress: np.ndarray, positions: np.ndarray
) -> np.ndarray:
    """``[b]``: for the padded references ``rows [b]`` of ``reference [n, 3, Lmax]`` (as
    :func:`pad_references`, true lengths ``lengths [n]``), the first index from ``progress [b]`` on of the
    point nearest to each of ``positions [b, 3]`` (padding repeats the last point, so it is never first and
    is not searched). Distances are ``sqrt((dx² + dy²) + dz²)``, the same floats as
    ``np.linalg.norm(..., axis=-1)``."""
    out = np.empty(len(rows), np.int64)
    rows = rows.astype(np.int64)
    _progress_kernel(
        reference, lengths[rows].astype(np.int64), rows, progress.astype(np.int64), positions, out
    )
    return out


@njit_cached()
def _progress_kernel(reference, lengths, rows, progress, positions, out):  # pragma: no cover - compiled
    dist = np.empty(reference.shape[2])
    for i in range(rows.shape[0]):
        ref, first, last = reference[rows[i]], progress[i], lengths[i]
        px, py, pz = positions[i, 0], positions[i, 1], positions[i, 2]
        ref_x, ref_y, ref_z = ref[0], ref[1], ref[2]
        for j in range(first, last):  # vectorised: the distances first, then the first smallest
            dx, dy, dz = ref_x[j] - px, ref_y[j] - py, ref_z[j] - pz
            dist[j] = np.sqrt((dx * dx + dy * dy) + dz * dz)
        best, best_j = np.inf, first
        for j in range(first, last):
            if dist[j] < best:
                best, best_j = dist[j], j
        out[i] = best_j


def reference_waypoints(
    reference: np.ndarray, lengths: np.ndarray, rows: np.ndarray, index: np.ndarray, horizon: int
) -> np.ndarray:
    """World ``[b, horizon, 3]``: the points after ``index [b]`` of the padded references ``rows [b]`` of
    ``reference [n, 3, Lmax]`` (as :func:`pad_references`), the last true point (``lengths - 1``) repeated
    past the end."""
    idx = np.minimum(index[:, None] + 1 + np.arange(horizon), lengths[rows, None] - 1)  # [b, horizon]
    return reference[rows[:, None], :, idx]


def end_reasons(hit: np.ndarray, seen: np.ndarray, moved: np.ndarray, growing: np.ndarray) -> np.ndarray:
    """``[b]`` end-reason codes after a step (:data:`RUNNING` or an index into :data:`END_REASONS`), by
    priority: collision (``hit``), stop (target ``seen``), stuck (``moved`` metres < STUCK_DISTANCE),
    diverging (``growing`` steps >= DIVERGING_STEPS)."""
    return np.select(
        [hit, seen, moved < STUCK_DISTANCE, growing >= DIVERGING_STEPS],
        [END_REASONS.index(r) for r in ("collision", "stop", "stuck", "diverging")],
        RUNNING,
    )
