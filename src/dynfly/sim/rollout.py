"""The closed loop: all active episodes observe, are planned for in one policy call, fly the first ``execute``
waypoints with the kinematic UAV, and end on stop, collision, stuck, diverging or the step limit.

Observations come from :func:`dynfly.data.episode.make_observation` (the function the datasets use), plus the
expert keys ``WAYPOINTS`` / ``TARGET`` from the reference at the current pose, so oracle front-ends and the
expert policy run unchanged. World NED metres; waypoints from the policy are in the current body frame.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np
import torch

from dynfly.data import schema
from dynfly.data.episode import Episode, expert_waypoints, instruction_features, make_observation
from dynfly.geometry import body_to_world, quat_to_yaw, world_to_body, yaw_to_quat
from dynfly.sim.city import City
from dynfly.sim.detector import target_visible
from dynfly.sim.policies import ExpertPolicy
from dynfly.sim.render import Renderer
from dynfly.sim.uav import fly
from dynfly.types import EpisodeLog

Policy = Callable[[dict[str, torch.Tensor]], torch.Tensor]
END_REASONS = ("stop", "collision", "stuck", "diverging", "step_limit")
STUCK_DISTANCE = 0.1  # metres moved in one step below which the drone is stuck
DIVERGING_STEPS = 10  # consecutive steps of growing distance to the target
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

    def _groups(self, episodes: list[Episode], rows: np.ndarray) -> dict[str, np.ndarray]:
        groups: dict[str, list[int]] = {}
        for r in rows:
            groups.setdefault(episodes[r].map_name, []).append(int(r))
        return {k: np.asarray(v) for k, v in groups.items()}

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
        pos = np.stack([e.reference[0] for e in episodes]).astype(np.float64)
        yaw = np.array([float(quat_to_yaw(e.orientation[0])) for e in episodes])
        targets = np.stack([e.target_position for e in episodes]).astype(np.float64)
        target_box = np.array([int(e.extras["target_box"]) for e in episodes])
        start_pos, start_quat = pos.copy(), yaw_to_quat(yaw)  # odometry origin: the take-off pose
        text = [instruction_features(e.instruction, self.instruction_length, self.vocab) for e in episodes]
        progress_idx = np.zeros(n, np.int64)
        flown: list[list[np.ndarray]] = [[p[None].copy()] for p in pos]
        commanded: list[list[np.ndarray]] = [[] for _ in range(n)]
        past_pos: list[list[np.ndarray]] = [[] for _ in range(n)]
        past_depth: list[list[np.ndarray]] = [[] for _ in range(n)]
        active = np.ones(n, bool)
        reason = [""] * n
        steps = np.zeros(n, np.int64)
        growing = np.zeros(n, np.int64)
        last_dist = np.linalg.norm(pos - targets, axis=1)
        collided_with = np.full(n, -1, np.int64)
        for step in range(max_steps):
            rows = np.flatnonzero(active)
            if len(rows) == 0:
                break
            quats = yaw_to_quat(yaw[rows])
            groups = self._groups(episodes, rows)
            depth_u8 = np.empty(
                (len(rows), len(schema.VIEWS), self.renderer.resolution, self.renderer.resolution), np.uint8
            )
            semantic = np.empty_like(depth_u8)
            where = {int(r): i for i, r in enumerate(rows)}
            for name, members in groups.items():
                local = np.array([where[int(r)] for r in members])
                views = self.renderer.render(
                    pos[members], quats[local], self.cities[name].boxes, self.cities[name].semantic
                )
                depth_u8[local], semantic[local] = views.depth_uint8(), views.semantic
            samples = []
            for i, r in enumerate(rows):
                e = episodes[r]
                past = np.asarray(past_pos[r]).reshape(-1, 3)
                obs = make_observation(
                    pos[r],
                    quats[i],
                    depth_u8[i],
                    semantic[i],
                    past,
                    np.stack(past_depth[r]) if past_depth[r] else None,
                    text[r][0],
                    history,
                    start_position=start_pos[r],
                    start_quat=start_quat[r],
                    instruction_numbers=text[r][1],
                )
                rest = e.reference[progress_idx[r] :]
                progress_idx[r] += int(np.argmin(np.linalg.norm(rest - pos[r], axis=1)))
                wp = world_to_body(
                    expert_waypoints(e.reference, int(progress_idx[r]), horizon), pos[r], quats[i]
                )
                obs[schema.WAYPOINTS] = wp.astype(np.float32)
                obs[schema.TARGET] = obs[schema.WAYPOINTS][schema.anchor_index(horizon)].copy()
                obs[schema.EPISODE] = np.int64(offset + r)
                obs[schema.FRAME] = np.int64(step)
                samples.append(obs)
            batch = {k: torch.from_numpy(np.stack([o[k] for o in samples])) for k in samples[0]}
            if device is not None:
                batch = {k: v.to(device) for k, v in batch.items()}
            with torch.no_grad():
                out = policy(batch)
            out = out.detach().to("cpu", torch.float64).numpy()
            if out.ndim != 3 or out.shape[0] != len(rows) or out.shape[2] != 3:
                raise ValueError(
                    f"rollout: policy returned shape {tuple(out.shape)}, expected [{len(rows)}, T, 3]"
                )
            if not np.isfinite(out).all():
                bad = [
                    episodes[rows[i]].episode_id for i in np.flatnonzero(~np.isfinite(out).all(axis=(1, 2)))
                ]
                raise ValueError(f"rollout: policy returned non-finite waypoints for episodes {bad[:5]}")
            world_wp = body_to_world(out, pos[rows], quats)  # [b, T, 3]
            k = min(execute, out.shape[1])
            new_pos, new_yaw = pos[rows].copy(), yaw[rows].copy()
            hit_now = np.zeros(len(rows), bool)
            for name, members in groups.items():
                local = np.array([where[int(r)] for r in members])
                flight = fly(
                    pos[members],
                    yaw[members],
                    world_wp[local, :k],
                    self.cities[name].boxes,
                    self.drone_radius,
                )
                new_pos[local], new_yaw[local], hit_now[local] = flight.positions, flight.yaw, flight.collided
                for j, r in enumerate(members):
                    if len(flight.logged[j]):
                        flown[r].append(flight.logged[j])
                    collided_with[r] = flight.hit[j]
            for i, r in enumerate(rows):
                commanded[r].append(world_wp[i])
                past_pos[r] = [*past_pos[r], pos[r].copy()][-history:] if history > 0 else []
                past_depth[r] = [*past_depth[r], depth_u8[i]][-history:] if history > 0 else []
            moved = np.linalg.norm(new_pos - pos[rows], axis=1)
            pos[rows], yaw[rows] = new_pos, new_yaw
            steps[rows] += 1
            seen = np.zeros(len(rows), bool)
            for name, members in groups.items():
                local = np.array([where[int(r)] for r in members])
                seen[local] = target_visible(
                    pos[members],
                    yaw_to_quat(yaw[members]),
                    target_box[members],
                    self.cities[name].boxes,
                    stop_distance,
                )
            dist = np.linalg.norm(pos[rows] - targets[rows], axis=1)
            growing[rows] = np.where(dist > last_dist[rows], growing[rows] + 1, 0)
            last_dist[rows] = dist
            for i, r in enumerate(rows):
                if hit_now[i]:
                    reason[r] = "collision"
                elif seen[i]:
                    reason[r] = "stop"
                elif moved[i] < STUCK_DISTANCE:
                    reason[r] = "stuck"
                elif growing[r] >= DIVERGING_STEPS:
                    reason[r] = "diverging"
                if reason[r]:
                    active[r] = False
            tick()
        return [
            self._log(
                episodes[r],
                split,
                flown[r],
                commanded[r],
                reason[r] or "step_limit",
                int(steps[r]),
                int(collided_with[r]) if reason[r] == "collision" else None,
                offset + r,
            )
            for r in range(n)
        ]

    def _log(
        self,
        episode: Episode,
        split: str,
        flown: list[np.ndarray],
        commanded: list[np.ndarray],
        reason: str,
        steps: int,
        hit: int | None,
        index: int,
    ) -> EpisodeLog:
        path = np.concatenate(flown)
        cmd = np.concatenate(commanded) if commanded else np.zeros((0, 3))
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
