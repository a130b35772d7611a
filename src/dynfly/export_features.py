"""Run a trained dynfly front-end over a data source's splits and write precomputed features.

``python -m dynfly.export_features ckpt_path=run/checkpoints/last.ckpt out=features/ [splits=[train,val]]``
``[batch_size=256] [data.source.root=...]``

The checkpoint gives the front-end (its weights and settings, as trained) and, from its stored config, the data
source; ``data.*`` arguments override the latter (e.g. ``data.source.root=/data/openuav``), and any other key is
an error naming it (a ``front_end.*`` setting would not change the trained front-end). The output is the format
of :mod:`dynfly.data.features`; train on it with ``data=features data.source.path=<out> front_end=precomputed``.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf
from torch.utils.data import DataLoader

from dynfly.checks import count
from dynfly.data import schema
from dynfly.data.features import FeaturesWriter
from dynfly.data.source import SPLITS, check_split, check_splits
from dynfly.errors import ConfigError
from dynfly.front_ends.base import FrontEnd
from dynfly.module_modes import evaluating
from dynfly.motion_layer import MotionLayer

log = logging.getLogger(__name__)


@torch.no_grad()
def export_features(
    front_end: FrontEnd,
    source,
    out: str | Path,
    splits: list[str] | tuple[str, ...],
    horizon: int,
    history: int,
    batch_size: int = 256,
    info: dict | None = None,
) -> Path:
    """Write ``front_end``'s context and predicted target for every sample of ``splits`` of ``source`` to ``out``
    (the front-end run in eval mode, its own mode after)."""
    with evaluating(front_end):
        writer = FeaturesWriter(out, horizon=horizon, info=info)
        for split in splits:
            check_split(split)
            ds = source.dataset(split, horizon, history, 1.0)
            if len(ds) == 0:
                log.warning(
                    "export_features: split %s of source %s has no samples; skipped", split, source.name
                )
                continue
            episodes = getattr(ds, "episodes", None) or source.episodes(split)
            # a features dataset names its episodes itself; a source without names them by index, as far as seen
            ids = [e.episode_id for e in episodes] or list(getattr(ds, "episode_ids", []))
            by_index = not ids
            for batch in DataLoader(ds, batch_size=batch_size, shuffle=False):
                intent = front_end(batch)
                n = batch[schema.TARGET].shape[0]
                if by_index:
                    ids += [str(i) for i in range(len(ids), int(batch[schema.EPISODE].max()) + 1)]
                writer.add(
                    split,
                    {
                        schema.CONTEXT: intent.context.float(),
                        schema.PRED_TARGET: intent.target.float().reshape(n, 3),
                        schema.WAYPOINTS: batch[schema.WAYPOINTS].float(),
                        schema.TARGET: batch[schema.TARGET].float(),
                        schema.EPISODE: batch[schema.EPISODE].long(),
                        schema.FRAME: batch[schema.FRAME].long(),
                    },
                    ids,
                )
        return writer.close()


PROG = "dynfly.export_features"


def main(argv: list[str] | None = None) -> Path:
    """``key=value`` arguments as in the module doc; ``-h`` / ``--help`` prints it. A missing or bad argument, a
    missing or foreign checkpoint, or an unknown split exits with status 1 and one line naming it
    (``HYDRA_FULL_ERROR=1``: the traceback, as for the Hydra entry points)."""
    from dynfly.build import build_source
    from dynfly.cli_arguments import key_value_arguments
    from dynfly.cli_errors import plain_errors

    with plain_errors(PROG):
        args = key_value_arguments(
            argv,
            __doc__.strip(),
            command=PROG,
            known=("ckpt_path", "out", "splits", "batch_size"),
            required=("ckpt_path", "out"),
            groups=("data",),
            hint="the front-end is the checkpoint's, as trained",
        )
        ckpt_path, out = str(args.pop("ckpt_path")), str(args.pop("out"))
        splits = split_names(args.pop("splits", None))
        batch_size = count("batch_size", args.pop("batch_size", 256), 1)
        layer = MotionLayer.from_checkpoint(ckpt_path, with_front_end=True)
        cfg = OmegaConf.merge(OmegaConf.create(layer.config), args)
        if "data" not in cfg or "source" not in cfg.data:
            raise ConfigError(
                f"ckpt_path={ckpt_path!r}: the run's config has no data.source to read samples from"
            )
        source = build_source(cfg)
        path = export_features(
            layer.front_end,  # type: ignore[arg-type]  # loaded with_front_end=True
            source,
            out,
            splits,
            horizon=int(cfg.horizon),
            history=int(cfg.data.get("history", 4)),
            batch_size=batch_size,
            info={"checkpoint": ckpt_path, "source": getattr(source, "name", "")},
        )
    print(f"{PROG}: wrote {path}")
    return path


def split_names(splits: Any) -> list[str]:
    """The ``splits`` argument (None: every split; ``train,val`` or ``[train,val]``) as a checked list."""
    if splits is None:
        return list(SPLITS)
    names = [s.strip() for s in splits.split(",")] if isinstance(splits, str) else [str(s) for s in splits]
    names = [s for s in names if s]
    check_splits(f"splits={splits!r}", names)
    if not names:
        raise ConfigError(f"splits={splits!r}: names no split; known: {', '.join(SPLITS)}")
    return names


if __name__ == "__main__":
    main()
