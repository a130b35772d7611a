"""Sensitivity figures: a metric against a swept numeric setting, mean +- std over seeds with every seed drawn."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from dynfly.metrics.names import DIFFICULTY_LABELS, SPLIT_LABELS, arrow


def sensitivity_figure(
    points: Mapping[str, Mapping[float, Sequence[float]]],
    *,
    x_label: str,
    split: str,
    difficulty: str,
    path_stem: Path,
    title: str = "",
) -> list[Path]:
    """Draw ``points[metric][x] = [one value per seed]`` as one panel per metric; write ``<stem>.png`` / ``.pdf``.

    Each panel shows the seed values as dots, their mean as a line and the sample std (``ddof=1``) as error bars.
    Returns the written paths.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    metrics = [m for m in points if points[m]]
    if not metrics:
        raise ValueError(f"sensitivity figure {path_stem.name!r}: no values to draw")
    columns = min(3, len(metrics))
    rows = int(np.ceil(len(metrics) / columns))
    fig, axes = plt.subplots(rows, columns, figsize=(3.4 * columns, 2.8 * rows), squeeze=False)
    for ax, metric in zip(axes.flat, metrics):
        xs = sorted(points[metric])
        means = [float(np.mean(points[metric][x])) for x in xs]
        stds = [float(np.std(points[metric][x], ddof=1)) if len(points[metric][x]) > 1 else 0.0 for x in xs]
        for x in xs:
            seeds = points[metric][x]
            ax.scatter([x] * len(seeds), seeds, s=12, alpha=0.5, color="tab:gray", zorder=2)
        ax.errorbar(xs, means, yerr=stds, marker="o", capsize=3, color="tab:blue", zorder=3)
        ax.set_xticks(xs)
        ax.set_xlabel(x_label)
        ax.set_title(f"{metric} {arrow(metric)}")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(metrics) :]:
        ax.set_visible(False)
    caption = f"{SPLIT_LABELS.get(split, split)}, {DIFFICULTY_LABELS.get(difficulty, difficulty)}"
    fig.suptitle(f"{title} ({caption})" if title else caption)
    fig.tight_layout()
    path_stem.parent.mkdir(parents=True, exist_ok=True)
    written = [path_stem.parent / f"{path_stem.name}.png", path_stem.parent / f"{path_stem.name}.pdf"]
    for path in written:
        fig.savefig(path, dpi=150)
    plt.close(fig)
    return written
