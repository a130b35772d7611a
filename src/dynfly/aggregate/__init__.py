"""Aggregate a Hydra multirun into the paper's tables: ``python -m dynfly.aggregate SWEEP_DIR``.

A sweep directory holds ``multirun.yaml`` (the sweep's config) and one folder per job (found at any depth, so
reruns written into ``SWEEP_DIR/rerun-*`` count) with ``.hydra/overrides.yaml`` and, when the job finished,
``metrics.json``: ``{"closed_loop": {split: {difficulty: {metric: v}}}, "open_loop": {...}, "seed": int,
"status": "ok"}``.

- Expected jobs are the cartesian product of ``hydra.sweeper.params`` and the command-line sweep overrides
  (``hydra.overrides.task``), expanded exactly as Hydra's BasicSweeper does.
- Jobs are grouped by their overrides without ``seed``; each group is one table row, named by the sweep file's
  ``dynfly_table.rows`` (``{label: {override_key: value}}``); a cell is mean +- sample std over the seeds with n.
- Missing jobs (never run) and failed jobs (no ``metrics.json`` or ``status != ok``) are listed by their
  overrides; ``--rerun-missing`` prints the commands that complete the sweep (``--run`` runs them).

The ``dynfly_table`` block of a sweep file (every key optional)::

    dynfly_table:
      name: components                     # output stem
      dataset: null                        # "measured, <dataset>" label; default: the `data` config choice
      rows: {MLP Head: {+experiment: mlp_head}, ...}
      tables:                              # default: one table of the navigation metrics
        - {key: components, title: ..., paper: component_ablation, splits: [test_unseen],
           difficulties: [full, easy, hard], metrics: [NDTW, SDTW, NE, SR, OSR, SPL],
           improvement: {label: Improvement, of: ROW, over: ROW}}
      figure: {x: head.n_ctrl, split: test_unseen, difficulty: full, metrics: [SR, NDTW, ...]}

Outputs go to ``SWEEP_DIR/tables/``: ``<key>.md|.tex|.csv|.long.csv`` per table, ``<name>.png|.pdf`` for a
figure, and ``summary.json`` (expected / finished / missing / failed jobs and every cell).
"""

from __future__ import annotations

from dynfly.aggregate.callback import AggregateCallback
from dynfly.aggregate.cli import main
from dynfly.aggregate.overrides import expected_jobs, split_override
from dynfly.aggregate.run import Aggregate, aggregate

__all__ = ["Aggregate", "AggregateCallback", "aggregate", "expected_jobs", "main", "split_override"]
