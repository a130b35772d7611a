"""The closed loop: all active episodes observe, are planned for in one policy call, fly the first ``execute``
waypoints with the kinematic UAV, and end on stop, collision, stuck, diverging or the step limit.

Observations come from :func:`dynfly.data.episode.make_observations` (the batched form of the function the
datasets use), plus the expert keys ``WAYPOINTS`` / ``TARGET`` from the reference at the current pose, so
oracle front-ends and the expert policy run unchanged. World NED metres; waypoints from the policy are in the
current body frame. The state of a chunk of episodes flown in lockstep lives in arrays over its episodes
(:mod:`dynfly.sim.lockstep`); only
the renderer, the UAV and the detector run once per map and step.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from dynfly.console import progress_bar
from dynfly.data import schema
from dynfly.data.episode import Episode, instruction_features, make_observations
from dynfly.geometry import body_to_world, world_to_body, yaw_to_quat
from dynfly.sim.city import City
from dynfly.sim.detector import target_visible
from dynfly.sim.lockstep import (
    END_REASONS,
    RUNNING,
    ChunkState,
    PerEpisode,
    progress_along,
    reference_waypoints,
)
from dynfly.sim.policies import ExpertPolicy
from dynfly.sim.render import Renderer
from dynfly.sim.uav import fly
from dynfly.types import EpisodeLog, Policy

PLOT_MARGIN = 15.0  # metres around an episode within which boxes are kept in its log (for plots)


@dataclass(frozen=True)
class FlightSettings:
    """How every episode of a rollout is flown: at most ``max_steps`` policy steps, ``execute`` waypoints of each
    plan of ``horizon`` flown before re-planning, stopped by the detector within ``stop_distance`` metres of the
    target, the observations carrying ``history`` past frames."""

    max_steps: int
    execute: int
    stop_distance: float
    history: int
    horizon: int


class ClosedLoopWorld:
    """Closed-loop evaluation over ``cities`` (by map name); episodes must carry ``extras['target_box']``."""

    expert_policy: Policy = ExpertPolicy()

    def __init__(
        self,
        cities: Mapping[str, City],
        resolution: int = 16,
        drone_radius: float = 0.5,
        instruction_length: int = 48,
        vocab: int = 1024,
    ) -> None:
        self.cities = dict(cities)
        self.renderer = Renderer(resolution)
        self.drone_radius = drone_radius
        self.instruction_length, self.vocab = instruction_length, vocab

    def _city(self, episode: Episode) -> City:
        if episode.map_name not in self.cities:
            raise ValueError(f"episode {episode.episode_id}: map {episode.map_name!r} is not in this world")
        if "target_box" not in episode.extras:
            raise ValueError(
                f"episode {episode.episode_id}: extras['target_box'] is missing (not an embedded episode)"
            )
        return self.cities[episode.map_name]

    def rollout(
        self,
        policy: Policy,
        episodes: Sequence[Episode],
        *,
        max_steps: int = 200,
        execute: int = 5,
        stop_distance: float = 18.0,
        batch_size: int = 256,
        history: int = 4,
        horizon: int = 7,
        split: str = "",
        progress: bool = True,
        device: str | torch.device | None = None,
    ) -> list[EpisodeLog]:
        """Flies ``policy`` on ``episodes``, ``batch_size`` of them in lockstep; one log per episode, in order."""
        if execute < 1 or max_steps < 1 or batch_size < 1:
            raise ValueError(
                f"rollout: execute={execute}, max_steps={max_steps}, batch_size={batch_size} must be >= 1"
            )
        for e in episodes:
            self._city(e)
        flight = FlightSettings(max_steps, execute, stop_distance, history, horizon)
        logs: list[EpisodeLog] = []
        with progress_bar("closed loop", progress) as bar:  # counts the episodes that have ended
            task = bar.add_task(split, total=len(episodes))
            for s in range(0, len(episodes), batch_size):
                chunk = list(episodes[s : s + batch_size])
                logs.extend(
                    self._rollout_chunk(
                        policy, chunk, s, flight, split, device, lambda ended: bar.advance(task, ended)
                    )
                )
        return logs

    def _rollout_chunk(
        self,
        policy: Policy,
        episodes: list[Episode],
        offset: int,
        flight: FlightSettings,
        split: str,
        device: str | torch.device | None,
        tick: Callable[[int], object],
    ) -> list[EpisodeLog]:
        """Flies one chunk of ``episodes`` (numbered from ``offset`` in the rollout) in lockstep to their ends;
        ``tick(k)`` is told of every k that end."""
        n = len(episodes)
        horizon, execute = flight.horizon, flight.execute
        text = [instruction_features(e.instruction, self.instruction_length, self.vocab) for e in episodes]
        state = ChunkState(episodes, text, flight.history, self.renderer.resolution)
        flown, commanded = PerEpisode(n), PerEpisode(n)
        flown.add(np.arange(n), state.pos.copy())
        for step in range(flight.max_steps):
            rows = np.flatnonzero(state.reason == RUNNING)
            if len(rows) == 0:
                break
            pos, quats = state.pos[rows], yaw_to_quat(state.yaw[rows])
            groups = state.map_groups(rows)
            depth_u8, semantic = self._render(state, rows, quats, groups)
            batch = self._observe(state, rows, quats, depth_u8, semantic, horizon)
            batch[schema.EPISODE] = (offset + rows).astype(np.int64)
            batch[schema.FRAME] = np.full(len(rows), step, np.int64)
            out = self._plan(policy, batch, device, episodes, rows)
            world_wp = body_to_world(out, pos, quats)  # [b, T, 3]
            commanded.add(np.repeat(rows, world_wp.shape[1]), world_wp.reshape(-1, 3))
            hit_now = self._fly(state, rows, groups, world_wp[:, : min(execute, out.shape[1])], flown)
            state.push_history(rows, pos, depth_u8)
            seen = self._seen(state, rows, groups, flight.stop_distance)
            state.end_step(rows, pos, hit_now, seen)
            tick(int((state.reason[rows] != RUNNING).sum()))
        tick(int((state.reason == RUNNING).sum()))  # those the step limit ends
        moved = np.flatnonzero(state.log_carry > 0)  # flown on since the last logged point
        flown.add(moved, state.pos[moved].copy())  # the log ends where the drone is
        return self._logs(episodes, state, flown, commanded, split, offset)

    def _observe(
        self,
        state: ChunkState,
        rows: np.ndarray,
        quats: np.ndarray,
        depth_u8: np.ndarray,
        semantic: np.ndarray,
        horizon: int,
    ) -> dict[str, np.ndarray]:
        """The observations of the episodes ``rows`` (poses ``state.pos[rows]``, ``quats [b, 4]``, views
        ``[b, V, R, R]``) and the expert keys: the ``horizon`` reference points after the progress along it,
        which this advances, in the body frame."""
        pos = state.pos[rows]
        past_pos, past_depth, past_count = state.history(rows)
        batch = make_observations(
            pos,
            quats,
            depth_u8,
            semantic,
            past_pos,
            past_depth,
            past_count,
            state.instruction_ids[rows],
            start_positions=state.start_pos[rows],
            start_quats=state.start_quat[rows],
            instruction_numbers=(state.instruction_numbers[rows], state.instruction_numbers_mask[rows]),
        )
        state.progress[rows] = progress_along(
            state.reference, state.reference_len, rows, state.progress[rows], pos
        )
        waypoints = reference_waypoints(
            state.reference, state.reference_len, rows, state.progress[rows], horizon
        )
        batch[schema.WAYPOINTS] = world_to_body(waypoints, pos, quats).astype(np.float32)
        batch[schema.TARGET] = batch[schema.WAYPOINTS][:, schema.anchor_index(horizon)].copy()
        return batch

    def _render(
        self, state: ChunkState, rows: np.ndarray, quats: np.ndarray, groups: list[tuple[str, np.ndarray]]
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(depth uint8, semantic) [b, V, R, R]`` of the episodes ``rows`` at their poses (positions
        ``state.pos[rows]``, ``quats [b, 4]``)."""
        depth_u8, semantic = self.renderer.uint8_views(len(rows))
        for name, local in groups:
            city = self.cities[name]
            self.renderer.render_uint8(
                state.pos[rows[local]], quats[local], city.boxes, city.semantic, depth_u8, semantic, local
            )
        return depth_u8, semantic

    def _plan(
        self, policy: Policy, batch: dict[str, np.ndarray], device, episodes: list[Episode], rows: np.ndarray
    ) -> np.ndarray:
        """The policy's body-frame waypoints ``float64 [b, T, 3]`` for ``batch`` (of the episodes ``rows``); a
        clear error if malformed."""
        tensors = {k: torch.from_numpy(v) for k, v in batch.items()}
        if device is not None:
            tensors = {k: v.to(device) for k, v in tensors.items()}
        with torch.no_grad():
            out = policy(tensors)
        out = out.detach().to("cpu", torch.float64).numpy()
        b = len(rows)
        if out.ndim != 3 or out.shape[0] != b or out.shape[2] != 3:
            raise ValueError(f"rollout: policy returned shape {tuple(out.shape)}, expected [{b}, T, 3]")
        if not np.isfinite(out).all():
            bad = [episodes[rows[i]].episode_id for i in np.flatnonzero(~np.isfinite(out).all(axis=(1, 2)))]
            raise ValueError(f"rollout: policy returned non-finite waypoints for episodes {bad[:5]}")
        return out

    def _fly(
        self,
        state: ChunkState,
        rows: np.ndarray,
        groups: list[tuple[str, np.ndarray]],
        waypoints: np.ndarray,
        flown: PerEpisode,
    ) -> np.ndarray:
        """Flies the episodes ``rows`` through world ``waypoints [b, k, 3]``, updating their poses and logging
        a flown point every metre of path; returns ``collided [b]``."""
        hit_now = np.zeros(len(rows), bool)
        for name, local in groups:
            members = rows[local]
            flight = fly(
                state.pos[members],
                state.yaw[members],
                waypoints[local],
                self.cities[name].boxes,
                self.drone_radius,
                carry=state.log_carry[members],
            )
            state.pos[members], state.yaw[members] = flight.positions, flight.yaw
            state.log_carry[members] = flight.carry
            hit_now[local], state.collided_with[members] = flight.collided, flight.hit
            flown.add(np.repeat(members, flight.logged_counts), flight.logged_points)
        return hit_now

    def _seen(
        self, state: ChunkState, rows: np.ndarray, groups: list[tuple[str, np.ndarray]], stop_distance: float
    ) -> np.ndarray:
        """``bool [b]``: the detector sees the target of each episode of ``rows`` within ``stop_distance``."""
        seen = np.zeros(len(rows), bool)
        for name, local in groups:
            members = rows[local]
            seen[local] = target_visible(
                state.pos[members],
                yaw_to_quat(state.yaw[members]),
                state.target_box[members],
                self.cities[name].boxes,
                stop_distance,
            )
        return seen

    def _logs(
        self,
        episodes: list[Episode],
        state: ChunkState,
        flown: PerEpisode,
        commanded: PerEpisode,
        split: str,
        offset: int,
    ) -> list[EpisodeLog]:
        """The logs of the chunk's episodes once they have all ended; each keeps the boxes within
        :data:`PLOT_MARGIN` of its reference and flown path (horizontally)."""
        paths, path_lo, path_hi = flown.split_with_bounds()
        commands = commanded.split()
        lo = np.minimum(state.reference.min(axis=2), path_lo)[:, :2] - PLOT_MARGIN  # [n, 2]
        hi = np.maximum(state.reference.max(axis=2), path_hi)[:, :2] + PLOT_MARGIN
        near: list[np.ndarray] = [np.zeros(0, bool)] * len(episodes)  # [M] of each episode's map
        for name, local in state.map_groups(np.arange(len(episodes))):
            boxes = self.cities[name].boxes
            masks = (
                (boxes[:, 3] >= lo[local, None, 0])
                & (boxes[:, 0] <= hi[local, None, 0])
                & (boxes[:, 4] >= lo[local, None, 1])
                & (boxes[:, 1] <= hi[local, None, 1])
            )
            for r, mask in zip(local.tolist(), masks, strict=True):
                near[r] = mask
        collision = END_REASONS.index("collision")
        logs = []
        for r, episode in enumerate(episodes):
            city, reason = self.cities[episode.map_name], int(state.reason[r])
            end = END_REASONS[reason] if reason != RUNNING else "step_limit"
            logs.append(
                EpisodeLog(
                    episode_id=episode.episode_id,
                    split=split,
                    difficulty=episode.difficulty,
                    reference=np.asarray(episode.reference, np.float64),
                    target_position=np.asarray(episode.target_position, np.float64),
                    flown=paths[r],
                    commanded=commands[r],
                    stopped=end == "stop",
                    end_reason=end,
                    steps=int(state.steps[r]),
                    extras={
                        "map_name": episode.map_name,
                        "episode_index": offset + r,
                        "collided_with": int(state.collided_with[r]) if reason == collision else None,
                        "boxes": city.boxes[near[r]],
                        "box_semantic": city.semantic[near[r]],
                        "target_box": city.boxes[int(episode.extras["target_box"])],
                    },
                )
            )
        return logs
