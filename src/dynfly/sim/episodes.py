"""Sampling one episode of the embedded world: a target object, a take-off point, the expert reference (trimmed
where the stop detector first fires), the instruction, and the rendered views at the image frames.

World NED metres. One image frame every :data:`IMAGE_EVERY` log frames (log frames ~1 m apart).
"""

from __future__ import annotations

import math

import numpy as np

from dynfly.data.episode import Episode
from dynfly.geometry import quat_to_yaw
from dynfly.sim.catalog import CATEGORIES
from dynfly.sim.city import City
from dynfly.sim.detector import target_visible
from dynfly.sim.instructions import make_instruction
from dynfly.sim.planner import Planner
from dynfly.sim.raycast import segment_collisions
from dynfly.sim.render import Renderer

IMAGE_EVERY = 5
LENGTH_PER_DISTANCE = 1.2  # typical reference length / straight start-to-target distance
_LEG_DIRECTIONS = 16
_MAP_MARGIN = 6.0  # metres kept from the map border for take-off points and legs


def _final_leg(city: City, planner: Planner, obj: int, rng: np.random.Generator, toward: np.ndarray):
    """A level straight leg ending in front of object ``obj`` and pointing at it: ``(leg_start_xy, leg_end_xy,
    altitude)`` or None. Prefers legs that come from the direction of ``toward`` (xy)."""
    box = city.boxes[city.object_box_index(obj)]
    centre = 0.5 * (box[:2] + box[3:5])
    half_diag = 0.5 * float(np.linalg.norm(box[3:5] - box[:2]))
    d_end = half_diag + rng.uniform(3.0, 6.0)
    d_start = d_end + rng.uniform(18.0, 24.0)
    altitude = -box[2] + rng.uniform(4.0, 8.0)
    angles = rng.uniform(0, 2 * math.pi) + np.arange(_LEG_DIRECTIONS) * 2 * math.pi / _LEG_DIRECTIONS
    units = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    free = planner.free_at(altitude)
    ok = []
    for u in units:
        a, b = centre + d_start * u, centre + d_end * u
        if a.min() < _MAP_MARGIN or a.max() > city.size - _MAP_MARGIN:
            continue
        if planner.height_at(np.stack([a, b]))[0] > 0 and not free[planner.cell_of(a)]:
            continue
        line = a[None] + np.linspace(0, 1, 12)[:, None] * (b - a)[None]
        if np.all(planner.height_at(line) + planner.clearance <= altitude):
            ok.append(u)
    if not ok:
        return None
    goal_dir = toward - centre
    goal_dir = goal_dir / max(1e-9, float(np.linalg.norm(goal_dir)))
    ok_arr = np.asarray(ok)
    best = np.argsort(-(ok_arr @ goal_dir))[:3]
    u = ok_arr[rng.choice(best)]
    return centre + d_start * u, centre + d_end * u, float(altitude)


def _take_off_point(
    city: City, planner: Planner, target_xy: np.ndarray, distance: float, rng: np.random.Generator
):
    """A free ground cell about ``distance`` from ``target_xy`` inside the map, or None."""
    for _ in range(12):
        ang = rng.uniform(0, 2 * math.pi)
        xy = target_xy + distance * np.array([math.cos(ang), math.sin(ang)])
        if xy.min() < _MAP_MARGIN or xy.max() > city.size - _MAP_MARGIN:
            continue
        i, j = planner.cell_of(xy)
        if planner.heights[i, j] == 0:
            return (np.array([i, j]) + 0.5) * planner.cell
    return None


def _flyable_reference(
    path: np.ndarray,
    quats: np.ndarray,
    city: City,
    row: int,
    path_length: tuple[float, float],
    stop_distance: float,
    drone_radius: float,
) -> tuple[np.ndarray, np.ndarray] | None:
    """A planned path ``[N, 3]`` (world NED) and its quaternions ``[N, 4]`` cut where the detector first sees the
    target box ``row`` within ``stop_distance`` (the expert stops there), or None: seen too early (before two
    image frames) or never, a segment that touches a box within ``drone_radius``, or a length outside
    ``path_length``."""
    fires = np.flatnonzero(target_visible(path, quats, np.full(len(path), row), city.boxes, stop_distance))
    if len(fires) == 0 or fires[0] < 2 * IMAGE_EVERY:
        return None
    path, quats = path[: fires[0] + 1], quats[: fires[0] + 1]
    frac, _ = segment_collisions(path[:-1], path[1:], city.boxes, drone_radius)
    if np.isfinite(frac).any():
        return None
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=-1).sum())
    lo, hi = path_length
    return (path, quats) if lo <= length <= hi else None


def sample_episode(
    city: City,
    planner: Planner,
    categories: list[int],
    path_length: tuple[float, float],
    rng: np.random.Generator,
    episode_id: str,
    stop_distance: float = 18.0,
    drone_radius: float = 0.5,
    tries: int = 40,
) -> Episode | None:
    """One episode whose target is an object of one of ``categories`` (catalog indices), reference length within
    ``path_length``; None when ``tries`` attempts found none. Views are not rendered here (see :func:`render`)."""
    targets = city.objects_of(categories)
    if len(targets) == 0:
        return None
    lo, hi = path_length
    for _ in range(tries):
        obj = int(rng.choice(targets))
        row = city.object_box_index(obj)
        box = city.boxes[row]
        centre = 0.5 * (box[:3] + box[3:])
        wanted = rng.uniform(lo, hi)
        start_xy = _take_off_point(city, planner, centre[:2], wanted / LENGTH_PER_DISTANCE, rng)
        if start_xy is None:
            continue
        leg = _final_leg(city, planner, obj, rng, start_xy)
        if leg is None:
            continue
        leg_start, leg_end, leg_alt = leg
        # flown only by a planner without a cruise altitude of its own (the embedded world's has one), but drawn
        # either way, so the rest of an episode's draws do not depend on that setting
        cruise = max(leg_alt + 5.0, rng.uniform(15.0, 60.0))
        start = np.array([start_xy[0], start_xy[1], -rng.uniform(1.5, 3.0)])
        start_yaw = rng.uniform(-math.pi, math.pi)
        planned = planner.plan(start, leg_start, leg_end, leg_alt, cruise, start_yaw)
        if planned is None:
            continue
        reference = _flyable_reference(*planned, city, row, path_length, stop_distance, drone_radius)
        if reference is None:
            continue
        path, quats = reference
        cat = CATEGORIES[int(city.object_category[obj])]
        caption = cat.captions[int(rng.integers(len(cat.captions)))]
        return Episode(
            episode_id=episode_id,
            map_name=city.name,
            instruction=make_instruction(path[0], float(quat_to_yaw(quats[0])), path[-1], caption),
            object_category=cat.name,
            target_position=centre,
            reference=path,
            orientation=quats,
            image_index=np.arange(0, len(path), IMAGE_EVERY, dtype=np.int64),
            extras={"target_box": row, "captions": list(cat.captions)},
        )
    return None


def render(episodes: list[Episode], city: City, renderer: Renderer) -> None:
    """Fills ``depth`` (uint8, metres * 2.55) and ``semantic`` of every episode of ``city`` at its image frames,
    rendering all frames of all of them in one batched call."""
    if not episodes:
        return
    pos = np.concatenate([e.reference[e.image_index] for e in episodes])
    quat = np.concatenate([e.orientation[e.image_index] for e in episodes])
    depth_u8, semantic = renderer.uint8_views(len(pos))
    renderer.render_uint8(pos, quat, city.boxes, city.semantic, depth_u8, semantic, np.arange(len(pos)))
    start = 0
    for e in episodes:
        n = e.n_frames
        e.depth, e.semantic = depth_u8[start : start + n], semantic[start : start + n]
        start += n
