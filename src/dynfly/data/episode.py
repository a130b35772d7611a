"""The episode record every data source produces (embedded world, OpenUAV) and the samples cut from it."""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from dynfly.compiled import lookup_uint8
from dynfly.data import schema
from dynfly.data.text import numbers, tokenize
from dynfly.geometry import quat_to_yaw, world_to_body, wrap_angle

EASY_MAX_LENGTH = 250.0  # metres of reference path; longer is "hard" (OpenUAV's rule)


@dataclass
class Episode:
    """One navigation episode, world frame NED metres.

    reference:   ``[N, 3]`` float64 positions at every log frame (~1 m apart); the expert's path.
    orientation: ``[N, 4]`` float64 quaternions [x, y, z, w] at every log frame.
    image_index: ``[F]`` int64 log-frame index of each image frame (every 5th log frame).
    depth:       ``[F, V, H, W]`` uint8 depth views at the image frames (metres * 2.55), or None.
    semantic:    ``[F, V, H, W]`` uint8 class ids at the image frames, or None.
    """

    episode_id: str
    map_name: str
    instruction: str
    object_category: str
    target_position: np.ndarray
    reference: np.ndarray
    orientation: np.ndarray
    image_index: np.ndarray
    depth: np.ndarray | None = None
    semantic: np.ndarray | None = None
    source: str = ""  # where it was read from (a file path for real data), for error messages
    extras: dict = field(default_factory=dict)

    @property
    def length(self) -> float:
        """Reference path length in metres (sum of |dp| over the log frames)."""
        return float(np.linalg.norm(np.diff(self.reference, axis=0), axis=-1).sum())

    @property
    def difficulty(self) -> str:
        return "easy" if self.length <= EASY_MAX_LENGTH else "hard"

    @property
    def n_frames(self) -> int:
        return len(self.image_index)


def expert_waypoints(reference: np.ndarray, log_index: int, horizon: int) -> np.ndarray:
    """World ``[T, 3]``: the reference points after ``log_index``, padded with the last point past the end."""
    idx = np.minimum(np.arange(log_index + 1, log_index + 1 + horizon), len(reference) - 1)
    return reference[idx]


def odometry(
    position: np.ndarray, quat: np.ndarray, start_position: np.ndarray, start_quat: np.ndarray
) -> np.ndarray:
    """``float32 [..., 4]``: ``position`` (world ``[..., 3]``) in the body frame of the start pose (world
    ``[..., 3]`` + quaternion ``[..., 4]``), metres, and the yaw change ``yaw(quat) - yaw(start_quat)`` in
    radians, wrapped to ``[-pi, pi)`` (positive = turned right). OpenUAV's ``trajectory`` rows hold the same
    relative pose."""
    position = np.asarray(position, np.float64)
    rel = world_to_body(position[..., None, :], start_position, start_quat)[..., 0, :]
    yaw_now = np.asarray(quat_to_yaw(np.asarray(quat)), np.float64)
    yaw_start = np.asarray(quat_to_yaw(np.asarray(start_quat)), np.float64)
    dyaw = wrap_angle(yaw_now - yaw_start)
    return np.concatenate([rel, dyaw[..., None]], axis=-1).astype(np.float32)


def instruction_features(
    text: str, length: int = 48, vocab: int = 1024
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    """What an instruction contributes to every observation: hashed word ids ``int64 [length]`` and its numbers
    ``(values float32 [K], mask bool [K])``, K = :data:`~dynfly.data.schema.INSTRUCTION_NUMBERS_K`. New arrays
    each call; the parsing of a text is remembered (evaluations parse the same episodes' texts again and
    again)."""
    ids, (values, mask) = _parsed_instruction(text, length, vocab)
    return ids.copy(), (values.copy(), mask.copy())


@functools.lru_cache(maxsize=1 << 14)
def _parsed_instruction(
    text: str, length: int, vocab: int
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    return tokenize(text, length, vocab), numbers(text, schema.INSTRUCTION_NUMBERS_K)


#: metres of every uint8 depth value of the current views, divided in float32 (a lookup table gives the same
#: floats as the division, at a fraction of its cost).
_VIEW_METRES = np.arange(256, dtype=np.float32) / np.float32(schema.DEPTH_UINT8_SCALE)


def history_mask(past_count: np.ndarray, history: int) -> np.ndarray:
    """``bool [B, history]``: which entries of right-aligned history buffers hold one of the
    ``past_count [B]`` most recent past frames (the last ``min(past_count, history)`` entries)."""
    return np.arange(history) >= history - np.asarray(past_count)[:, None]


def make_observations(
    positions: np.ndarray,
    quats: np.ndarray,
    depth_u8: np.ndarray | None,
    semantic: np.ndarray | None,
    past_positions: np.ndarray,
    past_depth_u8: np.ndarray | None,
    past_count: np.ndarray,
    instruction_ids: np.ndarray,
    *,
    start_positions: np.ndarray,
    start_quats: np.ndarray,
    instruction_numbers: tuple[np.ndarray, np.ndarray],
) -> dict[str, np.ndarray]:
    """The observation keys of :mod:`dynfly.data.schema` for a batch of B poses.

    positions ``[B, 3]`` and quats ``[B, 4]`` world; depth_u8 / semantic ``[B, V, H, W]`` (None: zero views of
    size 1). past_positions ``[B, history, 3]`` world and past_depth_u8 ``[B, history, V, H, W]`` (or None)
    are history buffers (``history`` may be 0), oldest first and right-aligned: of row b only the last
    ``past_count[b]`` entries are past frames (the rest is ignored; the observation has zeros there and
    ``history_mask`` False). start_positions ``[B, 3]`` / start_quats ``[B, 4]`` world: the odometry origins;
    instruction_ids ``[B, L]``; instruction_numbers: ``(values [B, K], mask [B, K])`` from
    :func:`dynfly.data.text.numbers`. Nothing given is written to; uint8 ``semantic``, ``past_depth_u8`` (where
    every entry is a past frame) and ``instruction_ids`` are taken into the observation as they are, not copied
    (the closed loop's are fresh each step: copying them cost ~2 us a row), so pass arrays nothing writes later."""
    if depth_u8 is None:
        depth_u8 = np.zeros((len(positions), len(schema.VIEWS), 1, 1), np.uint8)
    if semantic is None:
        semantic = np.zeros_like(depth_u8)
    history = past_positions.shape[1]
    mask = history_mask(past_count, history)
    body = world_to_body(past_positions, positions, quats)  # [B, history, 3]
    hist = np.where(mask[..., None], body, 0).astype(np.float32)
    if past_depth_u8 is None:
        hist_depth = np.zeros((len(positions), history, *depth_u8.shape[1:]), np.uint8)
    else:
        hist_depth = np.asarray(past_depth_u8, np.uint8)
        if not mask.all():
            hist_depth = np.where(mask[:, :, None, None, None], hist_depth, np.uint8(0))
    values, flags = instruction_numbers
    return {
        schema.DEPTH: lookup_uint8(_VIEW_METRES, depth_u8),
        schema.SEMANTIC: np.asarray(semantic, np.uint8),
        schema.HISTORY: hist,
        schema.HISTORY_MASK: mask,
        schema.HISTORY_DEPTH: hist_depth,
        schema.INSTRUCTION: np.asarray(instruction_ids),
        schema.INSTRUCTION_NUMBERS: np.asarray(values, np.float32),
        schema.INSTRUCTION_NUMBERS_MASK: np.asarray(flags, bool),
        schema.ODOMETRY: odometry(positions, quats, start_positions, start_quats),
        schema.POSE: np.concatenate([positions, quats], axis=-1).astype(np.float32),
    }


def _history_buffer(past: np.ndarray, history: int) -> np.ndarray:
    """``[1, history, ...]``: the last ``min(len(past), history)`` rows of ``past [k, ...]``,
    right-aligned."""
    k = min(len(past), history)
    buffer = np.zeros((1, history, *past.shape[1:]), past.dtype)
    buffer[0, history - k :] = past[len(past) - k :]
    return buffer


def make_observation(
    position: np.ndarray,
    quat: np.ndarray,
    depth_u8: np.ndarray | None,
    semantic: np.ndarray | None,
    past_positions: np.ndarray,
    past_depth_u8: np.ndarray | None,
    instruction_ids: np.ndarray,
    history: int,
    *,
    start_position: np.ndarray,
    start_quat: np.ndarray,
    instruction_numbers: tuple[np.ndarray, np.ndarray],
) -> dict[str, np.ndarray]:
    """The observation keys of :mod:`dynfly.data.schema` for one pose (:func:`make_observations` of one row).

    position ``[3]`` and quat ``[4]`` world; depth_u8 / semantic ``[V, H, W]`` (None: zero views of size 1);
    past_positions ``[k, 3]`` world, oldest first (k may be 0); past_depth_u8 ``[k, V, H, W]`` or None.
    Only the last ``history`` past entries are kept; missing ones are zero with ``history_mask`` False.
    start_position ``[3]`` / start_quat ``[4]`` world: the pose of the episode's first image frame (odometry
    origin); instruction_numbers: ``(values [K], mask [K])`` from :func:`dynfly.data.text.numbers`.
    """
    past_positions = np.asarray(past_positions).reshape(-1, 3)
    k = min(len(past_positions), history)
    obs = make_observations(
        np.asarray(position)[None],
        np.asarray(quat)[None],
        None if depth_u8 is None else depth_u8[None],
        None if semantic is None else np.array(semantic, np.uint8)[None],  # the sample's own: not a view
        _history_buffer(past_positions, history),
        None if past_depth_u8 is None else _history_buffer(past_depth_u8, history),
        np.array([k]),
        np.asarray(instruction_ids)[None],
        start_positions=np.asarray(start_position)[None],
        start_quats=np.asarray(start_quat)[None],
        instruction_numbers=(
            np.asarray(instruction_numbers[0])[None],
            np.asarray(instruction_numbers[1])[None],
        ),
    )
    return {key: value[0] for key, value in obs.items()}


def make_sample(
    episode: Episode,
    frame: int,
    horizon: int,
    history: int,
    instruction_ids: np.ndarray,
    instruction_numbers: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict:
    """The full sample (observation + expert) of ``episode`` at image frame ``frame``; the odometry origin is the
    pose of image frame 0. ``instruction_numbers`` default to those parsed from ``episode.instruction``."""
    if instruction_numbers is None:
        instruction_numbers = numbers(episode.instruction, schema.INSTRUCTION_NUMBERS_K)
    i, i0 = int(episode.image_index[frame]), int(episode.image_index[0])
    position, quat = episode.reference[i], episode.orientation[i]
    past = episode.image_index[max(0, frame - history) : frame]
    depth = episode.depth
    obs = make_observation(
        position,
        quat,
        None if depth is None else depth[frame],
        None if episode.semantic is None else episode.semantic[frame],
        episode.reference[past],
        None if depth is None else depth[max(0, frame - history) : frame],
        instruction_ids,
        history,
        start_position=episode.reference[i0],
        start_quat=episode.orientation[i0],
        instruction_numbers=instruction_numbers,
    )
    waypoints = world_to_body(expert_waypoints(episode.reference, i, horizon), position, quat).astype(
        np.float32
    )
    obs[schema.WAYPOINTS] = waypoints
    obs[schema.TARGET] = waypoints[schema.anchor_index(horizon)].copy()
    obs[schema.FRAME] = np.int64(frame)
    return obs


class EpisodeDataset:
    """Map-style dataset of one sample per (episode, image frame); collate with torch's default collate.

    ``frames``: optional explicit list of ``(episode_index, frame)`` pairs (e.g. OpenUAV split files);
    by default every image frame of every episode except the last (which has no future).
    """

    def __init__(
        self,
        episodes: list[Episode],
        horizon: int = 7,
        history: int = 4,
        instruction_length: int = 48,
        vocab: int = 1024,
        frames: list[tuple[int, int]] | None = None,
    ) -> None:
        self.episodes = episodes
        self.horizon, self.history = horizon, history
        self._text = [instruction_features(e.instruction, instruction_length, vocab) for e in episodes]
        if frames is None:
            frames = [(e, f) for e, ep in enumerate(episodes) for f in range(max(ep.n_frames - 1, 1))]
        self.frames = frames

    def __len__(self) -> int:
        return len(self.frames)

    def __getitem__(self, index: int) -> dict:
        e, f = self.frames[index]
        ids, nums = self._text[e]
        sample = make_sample(self.episodes[e], f, self.horizon, self.history, ids, nums)
        sample[schema.EPISODE] = np.int64(e)
        return sample
