"""Top-down and 3-D plots of closed-loop episodes: reference vs flown path vs commanded waypoints (matplotlib Agg).

Buildings come from each log's ``extras['boxes']`` (filled by :class:`~dynfly.sim.rollout.ClosedLoopWorld`).
Plots show x (north) up and y (east) right, altitude as height above ground (``-z``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from dynfly.data import schema
from dynfly.types import EpisodeLog


def _pick(logs: list[EpisodeLog], n: int) -> list[EpisodeLog]:
    if len(logs) <= n:
        return list(logs)
    idx = np.linspace(0, len(logs) - 1, n).round().astype(int)
    return [logs[i] for i in idx]


def _title(log: EpisodeLog) -> str:
    final = float(np.linalg.norm(log.flown[-1] - log.target_position))
    return f"{log.episode_id}\n{log.difficulty}, {log.end_reason}, {log.steps} steps, {final:.0f} m to target"


def plot_episodes(
    logs: list[EpisodeLog], path_png: str | Path, n: int = 4, success_radius: float = 20.0
) -> list[Path]:
    """Draws up to ``n`` episodes (spread over ``logs``): ``path_png`` gets the top-down view (with the
    ``success_radius`` circle, metres, around each target) and ``<stem>_3d.png`` beside it the 3-D view. Returns
    both paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path_png = Path(path_png)
    path_png.parent.mkdir(parents=True, exist_ok=True)
    chosen = _pick(logs, n)
    if not chosen:
        raise ValueError("plot_episodes: no episode logs to draw")
    cols = min(len(chosen), 4)
    rows = math.ceil(len(chosen) / cols)

    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 4.4 * rows), squeeze=False)
    for ax, log in zip(axes.ravel(), chosen):
        _draw_top_down(ax, log, success_radius)
    for ax in axes.ravel()[len(chosen) :]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path_png, dpi=110)
    plt.close(fig)

    fig = plt.figure(figsize=(4.6 * cols, 4.4 * rows))
    for k, log in enumerate(chosen):
        ax = fig.add_subplot(rows, cols, k + 1, projection="3d")
        _draw_3d(ax, log)
        if k == 0:
            ax.legend(fontsize=7)
    fig.tight_layout()
    path_3d = path_png.with_name(path_png.stem + "_3d.png")
    fig.savefig(path_3d, dpi=110)
    plt.close(fig)
    return [path_png, path_3d]


def _draw_top_down(ax: Any, log: EpisodeLog, success_radius: float) -> None:
    """One episode seen from above (x north up, y east right): buildings and objects, the three paths, start,
    target and the success circle."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    boxes = log.extras.get("boxes", np.zeros((0, 6)))
    sem = log.extras.get("box_semantic", np.full(len(boxes), schema.SEMANTIC_BUILDING))
    for b, s in zip(boxes, sem):
        building = s == schema.SEMANTIC_BUILDING
        ax.add_patch(
            Rectangle(
                (b[1], b[0]),
                b[4] - b[1],
                b[3] - b[0],
                facecolor="0.75" if building else "tab:olive",
                edgecolor="0.45",
                lw=0.5,
                alpha=0.8,
            )
        )
    ref, flown, cmd = log.reference, log.flown, log.commanded
    if len(cmd):
        ax.plot(cmd[:, 1], cmd[:, 0], ".", color="tab:orange", ms=3, alpha=0.5, label="commanded")
    ax.plot(ref[:, 1], ref[:, 0], "-", color="tab:blue", lw=2.5, label="reference")
    ax.plot(flown[:, 1], flown[:, 0], "--", color="tab:red", lw=1.5, label="flown")
    ax.plot(ref[0, 1], ref[0, 0], "o", color="k", ms=5, label="start")
    target = log.target_position
    ax.plot(target[1], target[0], "*", color="tab:green", ms=14, label="target")
    circle = plt.Circle(
        (target[1], target[0]), success_radius, fill=False, ls="--", color="tab:green", lw=0.8
    )
    ax.add_patch(circle)
    pts = np.concatenate([ref, flown])
    lo, hi = pts[:, :2].min(0) - 20, pts[:, :2].max(0) + 20
    ax.set_xlim(lo[1], hi[1])
    ax.set_ylim(lo[0], hi[0])
    ax.set_aspect("equal")
    ax.set_xlabel("y east (m)")
    ax.set_ylabel("x north (m)")
    ax.set_title(_title(log), fontsize=8)


def _draw_3d(ax: Any, log: EpisodeLog) -> None:
    """One episode in 3-D (y east, x north, height above ground ``-z``): the three paths and the target."""
    ref, flown, cmd = log.reference, log.flown, log.commanded
    if len(cmd):
        ax.scatter(cmd[:, 1], cmd[:, 0], -cmd[:, 2], color="tab:orange", s=2, alpha=0.4, label="commanded")
    ax.plot(ref[:, 1], ref[:, 0], -ref[:, 2], color="tab:blue", lw=2.5, label="reference")
    ax.plot(flown[:, 1], flown[:, 0], -flown[:, 2], "--", color="tab:red", lw=1.5, label="flown")
    t = log.target_position
    ax.scatter([t[1]], [t[0]], [-t[2]], color="tab:green", marker="*", s=80, label="target")
    ax.set_xlabel("y east (m)", fontsize=7)
    ax.set_ylabel("x north (m)", fontsize=7)
    ax.set_zlabel("height (m)", fontsize=7)
    ax.set_title(_title(log), fontsize=8)
