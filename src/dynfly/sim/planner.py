"""Expert reference paths: A* on a coarse height grid at a cruise altitude, string-pulled and corner-smoothed, an
altitude profile that takes off, climbs over lower buildings and descends onto a straight final leg toward the
target, resampled to ~1 m log frames with a heading along the motion.

World frame NED, metres; altitudes here are heights above the ground (``h = -z``).
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from dynfly.geometry import yaw_to_quat
from dynfly.sim.city import MAX_BUILDING_HEIGHT


def height_grid(boxes: np.ndarray, size: float, cell: float, inflate: float) -> np.ndarray:
    """``[G, G]`` the tallest box height (m) overlapping each ``cell``-sized square, boxes grown by ``inflate``
    horizontally; ``G = ceil(size / cell)``, cell ``(i, j)`` covers ``x in [i, i+1) * cell``, ``y in [j, j+1) * cell``."""
    g = math.ceil(size / cell)
    grid = np.zeros((g, g), np.float64)
    for b in boxes:
        i0, j0 = (max(0, math.floor((v - inflate) / cell)) for v in (b[0], b[1]))
        i1, j1 = (min(g, math.ceil((v + inflate) / cell)) for v in (b[3], b[4]))
        if i1 > i0 and j1 > j0:
            np.maximum(grid[i0:i1, j0:j1], -b[2], out=grid[i0:i1, j0:j1])
    return grid


def astar(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]] | None:
    """Shortest 8-connected path of free cells from ``start`` to ``goal`` (inclusive), or None if unreachable."""
    g_rows, g_cols = free.shape
    if not (free[start] and free[goal]):
        return None
    flat = free.ravel().tolist()
    s, t = start[0] * g_cols + start[1], goal[0] * g_cols + goal[1]
    ti, tj = goal
    moves = [(di, dj, math.hypot(di, dj)) for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj]
    cost = {s: 0.0}
    parent = {s: -1}
    heap = [(0.0, 0.0, s)]
    closed = set()
    while heap:
        _, c, node = heapq.heappop(heap)
        if node in closed:
            continue
        if node == t:
            path = []
            while node != -1:
                path.append((node // g_cols, node % g_cols))
                node = parent[node]
            return path[::-1]
        closed.add(node)
        i, j = divmod(node, g_cols)
        for di, dj, step in moves:
            ni, nj = i + di, j + dj
            if 0 <= ni < g_rows and 0 <= nj < g_cols:
                nb = ni * g_cols + nj
                if not flat[nb] or nb in closed:
                    continue
                if di and dj and not (flat[i * g_cols + nj] and flat[ni * g_cols + j]):
                    continue  # no corner cutting between two blocked cells
                nc = c + step
                if nc < cost.get(nb, math.inf):
                    cost[nb] = nc
                    parent[nb] = node
                    heapq.heappush(heap, (nc + math.hypot(ni - ti, nj - tj), nc, nb))
    return None


def segment_free(free: np.ndarray, a: np.ndarray, b: np.ndarray, cell: float) -> bool:
    """Whether the straight xy segment ``a -> b`` (metres) crosses only free cells (sampled every cell / 4)."""
    n = max(2, math.ceil(np.linalg.norm(b - a) / (cell / 4)) + 1)
    pts = a[None] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None]
    ij = np.floor(pts / cell).astype(np.int64)
    inside = (ij >= 0).all(1) & (ij[:, 0] < free.shape[0]) & (ij[:, 1] < free.shape[1])
    return bool(inside.all() and free[ij[:, 0], ij[:, 1]].all())


def string_pull(points: np.ndarray, free: np.ndarray, cell: float) -> np.ndarray:
    """Greedy line-of-sight shortcut of a polyline ``[N, 2]`` over the free grid (keeps both ends)."""
    out, i = [points[0]], 0
    while i < len(points) - 1:
        j = len(points) - 1
        while j > i + 1 and not segment_free(free, points[i], points[j], cell):
            j -= 1
        out.append(points[j])
        i = j
    return np.asarray(out)


def chaikin(points: np.ndarray, iterations: int = 2) -> np.ndarray:
    """Chaikin corner cutting of a polyline ``[N, d]``, end points kept (the last segment keeps its direction)."""
    for _ in range(iterations):
        if len(points) < 3:
            return points
        a, b = points[:-1], points[1:]
        q, r = 0.75 * a + 0.25 * b, 0.25 * a + 0.75 * b
        inner = np.stack([q, r], axis=1).reshape(-1, points.shape[1])[1:-1]
        points = np.concatenate([points[:1], inner, points[-1:]])
    return points


def arc_length(points: np.ndarray) -> np.ndarray:
    """``[N]`` cumulative length along a polyline ``[N, d]`` (0 first)."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=-1))])


def resample(points: np.ndarray, spacing: float = 1.0) -> np.ndarray:
    """``[M, d]`` points at equal arc-length steps as close to ``spacing`` as fits (both ends kept)."""
    s = arc_length(points)
    if s[-1] <= 0:
        return points[:1].copy()
    n = max(1, round(s[-1] / spacing))
    q = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(q, s, points[:, k]) for k in range(points.shape[1])], axis=-1)


def chord_walk(points: np.ndarray, spacing: float = 1.0) -> np.ndarray:
    """``[M, d]`` points along a polyline ``[N, d]`` exactly ``spacing`` apart (straight-line distance), starting at
    its first point; the end point is appended when the remainder exceeds ``spacing / 2`` (the last step is then
    shorter), otherwise the last walked point stands for it."""
    out = [points[0]]
    seg, u0 = 0, 0.0
    cur = points[0]
    while seg < len(points) - 1:
        a, b = points[seg], points[seg + 1]
        d, f = b - a, a - cur
        dd = float(d @ d)
        if dd < 1e-18:
            seg, u0 = seg + 1, 0.0
            continue
        # |f + u d| = spacing, the larger root beyond u0 (cur lies inside the sphere at u0)
        half_b, c = float(f @ d), float(f @ f) - spacing * spacing
        disc = half_b * half_b - dd * c
        u = (-half_b + math.sqrt(max(disc, 0.0))) / dd if disc >= 0 else -1.0
        if u0 - 1e-12 <= u <= 1.0:
            cur = a + u * d
            out.append(cur)
            u0 = u
        else:
            seg, u0 = seg + 1, 0.0
    if np.linalg.norm(points[-1] - out[-1]) > spacing / 2:
        out.append(points[-1])
    return np.asarray(out)


def slope_envelope(required: np.ndarray, ds: float, slope: float) -> np.ndarray:
    """The lowest profile ``>= required`` whose slope is at most ``slope`` (per metre, samples ``ds`` apart)."""
    env = required.astype(np.float64).copy()
    drop = slope * ds
    for i in range(1, len(env)):
        env[i] = max(env[i], env[i - 1] - drop)
    for i in range(len(env) - 2, -1, -1):
        env[i] = max(env[i], env[i + 1] - drop)
    return env


def headings(points: np.ndarray, start_yaw: float) -> np.ndarray:
    """``[N]`` yaw of the arrival direction at each point (``points[i] - points[i-1]``); ``start_yaw`` at point 0
    and carried over where the motion is (nearly) vertical."""
    yaw = np.empty(len(points))
    yaw[0] = start_yaw
    d = np.diff(points[:, :2], axis=0)
    for i in range(1, len(points)):
        dx, dy = d[i - 1]
        yaw[i] = math.atan2(dy, dx) if dx * dx + dy * dy > 1e-8 else yaw[i - 1]
    return yaw


DEFAULT_CRUISE = (
    MAX_BUILDING_HEIGHT + 3.0
)  # m above ground: clears every building, so references fly straight
CRUISE_OVER_LEG = 5.0  # metres the cruise altitude keeps above the final leg


class Planner:
    """Reference paths through one city.

    ``cell``: grid resolution (m); ``clearance``: horizontal and vertical margin kept from every box (m);
    ``climb``: the steepest climb / descent (metres up per metre along the path); ``cruise``: the cruise altitude
    (m above ground) of every reference, at least :data:`CRUISE_OVER_LEG` over its final leg, so that the height
    to fly follows from the distances flown and left (None: each :meth:`plan` call's own ``cruise``).
    """

    def __init__(
        self,
        boxes: np.ndarray,
        size: float,
        cell: float = 4.0,
        clearance: float = 3.0,
        climb: float = 0.8,
        cruise: float | None = DEFAULT_CRUISE,
    ):
        if cruise is not None and not cruise > clearance:
            raise ValueError(f"planner: cruise={cruise!r} must exceed clearance={clearance!r} (metres)")
        self.size, self.cell, self.clearance, self.climb = size, cell, clearance, climb
        self.cruise = None if cruise is None else float(cruise)
        self.heights = height_grid(boxes, size, cell, clearance)

    def cell_of(self, xy: np.ndarray) -> tuple[int, int]:
        g = self.heights.shape[0]
        i, j = (min(g - 1, max(0, int(v // self.cell))) for v in xy)
        return i, j

    def height_at(self, xy: np.ndarray) -> np.ndarray:
        """``[N]`` inflated obstacle height under each xy ``[N, 2]`` (0 outside the map)."""
        ij = np.floor(xy / self.cell).astype(np.int64)
        g = self.heights.shape[0]
        inside = (ij >= 0).all(1) & (ij < g).all(1)
        out = np.zeros(len(xy))
        out[inside] = self.heights[ij[inside, 0], ij[inside, 1]]
        return out

    def free_at(self, altitude: float) -> np.ndarray:
        """Bool ``[G, G]``: cells a drone can cross at ``altitude`` (m above ground)."""
        return self.heights + self.clearance <= altitude

    def route(self, start_xy: np.ndarray, goal_xy: np.ndarray, altitude: float) -> np.ndarray | None:
        """Smoothed xy polyline ``[N, 2]`` from ``start_xy`` to ``goal_xy`` at ``altitude``, or None."""
        free = self.free_at(altitude)
        cells = astar(free, self.cell_of(start_xy), self.cell_of(goal_xy))
        if cells is None:
            return None
        centres = (np.asarray(cells, np.float64) + 0.5) * self.cell
        pts = (
            np.concatenate([start_xy[None], centres[1:-1], goal_xy[None]])
            if len(centres) > 2
            else np.stack([start_xy, goal_xy])
        )
        return string_pull(pts, free, self.cell)

    def plan(
        self,
        start: np.ndarray,
        leg_start_xy: np.ndarray,
        leg_end_xy: np.ndarray,
        leg_altitude: float,
        cruise: float,
        start_yaw: float,
        spacing: float = 1.0,
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """A reference from ``start`` (world ``[3]``) to the final leg ``leg_start_xy -> leg_end_xy`` flown level at
        ``leg_altitude``; cruise at ``cruise`` m in between. Returns positions ``[N, 3]`` and quaternions
        ``[N, 4]`` exactly ``spacing`` m apart (the last step may be shorter), or None when no route exists (or the climb
        cannot clear what stands right after the take-off point). The planner's own ``cruise``, when set, replaces
        the ``cruise`` given here."""
        if self.cruise is not None:
            cruise = max(self.cruise, leg_altitude + CRUISE_OVER_LEG)
        route = self.route(start[:2], leg_start_xy, cruise)
        if route is None:
            return None
        xy = chaikin(np.concatenate([route, leg_end_xy[None]]), iterations=3)
        xy = resample(xy, 0.5)
        s = arc_length(xy)
        s_leg = float(s[np.argmin(np.linalg.norm(xy - leg_start_xy, axis=1))])
        h0 = -float(start[2])
        base = np.minimum.reduce(
            [
                np.full_like(s, cruise),
                h0 + self.climb * s,
                leg_altitude + self.climb * np.maximum(0.0, s_leg - s),
            ]
        )
        base[s >= s_leg] = leg_altitude
        under = self.height_at(xy)
        required = np.where(under > 0, under + self.clearance, 0.0)  # climb over what lies under the route
        profile = np.maximum(base, slope_envelope(required, 0.5, self.climb))
        if profile[0] > h0 + 1e-6:
            return None  # an obstacle too tall to out-climb right after take-off
        path = chord_walk(np.concatenate([xy, -profile[:, None]], axis=1), spacing)
        quats = yaw_to_quat(headings(path, start_yaw))
        return path, quats
