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

import numpy as np
import torch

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
from dynfly.types import EpisodeLog

Policy = Callable[[dict[str, torch.Tensor]], torch.Tensor]
PLOT_MARGIN = 15.0  # metres around an episode within which boxes are kept in its log (for plots)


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
        logs: list[EpisodeLog] = []
        from rich.progress import Progress

        with Progress(disable=not progress, transient=True) as bar:
            for s in range(0, len(episodes), batch_size):
                chunk = list(episodes[s : s + batch_size])
                task = bar.add_task(f"closed loop {split} {s + len(chunk)}/{len(episodes)}", total=max_steps)
                logs.extend(
                    self._rollout_chunk(
                        policy,
                        chunk,
                        s,
                        max_steps,
                        execute,
                        stop_distance,
                        history,
                        horizon,
                        split,
                        device,
                        lambda: bar.advance(task),  # noqa: B023 - task is used within this iteration
                    )
                )
        return logs

    def _rollout_chunk(
        self,
        policy,
        episodes,
        offset,
        max_steps,
        execute,
        stop_distance,
        history,
        horizon,
        split,
        device,
        tick,
    ) -> list[EpisodeLog]:
        n = len(episodes)
        text = [instruction_features(e.instruction, self.instruction_length, self.vocab) for e in episodes]
        state = ChunkState(episodes, text, history, self.renderer.resolution)
        flown, commanded = PerEpisode(n), PerEpisode(n)
        flown.add(np.arange(n), state.pos.copy())
        for step in range(max_steps):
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
            seen = self._seen(state, rows, groups, stop_distance)
            state.end_step(rows, pos, hit_now, seen)
            tick()
        paths, commands = flown.split(), commanded.split()
        return [
            self._log(
                episodes[r],
                split,
                paths[r],
                commands[r],
                END_REASONS[state.reason[r]] if state.reason[r] != RUNNING else "step_limit",
                int(state.steps[r]),
                int(state.collided_with[r]) if state.reason[r] == END_REASONS.index("collision") else None,
                offset + r,
            )
            for r in range(n)
        ]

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
        batch = make_observations(
            pos,
            quats,
            depth_u8,
            semantic,
            state.past_pos[rows],
            state.past_depth[rows],
            state.past_count[rows],
            state.instruction_ids[rows],
            start_positions=state.start_pos[rows],
            start_quats=state.start_quat[rows],
            instruction_numbers=(state.instruction_numbers[rows], state.instruction_numbers_mask[rows]),
        )
        state.progress[rows] = progress_along(state.reference, rows, state.progress[rows], pos)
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
        res = self.renderer.resolution
        depth_u8 = np.empty((len(rows), len(schema.VIEWS), res, res), np.uint8)
        semantic = np.empty_like(depth_u8)
        for name, local in groups:
            city = self.cities[name]
            views = self.renderer.render(state.pos[rows[local]], quats[local], city.boxes, city.semantic)
            depth_u8[local], semantic[local] = views.depth_uint8(), views.semantic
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
        the flown points; returns ``collided [b]``."""
        hit_now = np.zeros(len(rows), bool)
        for name, local in groups:
            members = rows[local]
            flight = fly(
                state.pos[members],
                state.yaw[members],
                waypoints[local],
                self.cities[name].boxes,
                self.drone_radius,
            )
            state.pos[members], state.yaw[members] = flight.positions, flight.yaw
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

    def _log(
        self,
        episode: Episode,
        split: str,
        path: np.ndarray,
        cmd: np.ndarray,
        reason: str,
        steps: int,
        hit: int | None,
        index: int,
    ) -> EpisodeLog:
        city = self.cities[episode.map_name]
        pts = np.concatenate([episode.reference, path])
        lo, hi = pts[:, :2].min(0) - PLOT_MARGIN, pts[:, :2].max(0) + PLOT_MARGIN
        near = (
            (city.boxes[:, 3] >= lo[0])
            & (city.boxes[:, 0] <= hi[0])
            & (city.boxes[:, 4] >= lo[1])
            & (city.boxes[:, 1] <= hi[1])
        )
        return EpisodeLog(
            episode_id=episode.episode_id,
            split=split,
            difficulty=episode.difficulty,
            reference=np.asarray(episode.reference, np.float64),
            target_position=np.asarray(episode.target_position, np.float64),
            flown=path,
            commanded=cmd,
            stopped=reason == "stop",
            end_reason=reason,
            steps=steps,
            extras={
                "map_name": episode.map_name,
                "episode_index": index,
                "collided_with": hit,
                "boxes": city.boxes[near],
                "box_semantic": city.semantic[near],
                "target_box": city.boxes[int(episode.extras["target_box"])],
            },
        )
