"""Run a trained dynfly front-end over a data source's splits and write precomputed features.

``python -m dynfly.export_features ckpt_path=run/checkpoints/last.ckpt out=features/ [splits=[train,val]]``
``[batch_size=256] [data.source.root=...]``

The checkpoint's stored config gives the front-end and the data source (any other ``key=value`` overrides it,
e.g. ``data.source.root=/data/openuav``). The output is the format of :mod:`dynfly.data.features`; train on it
with ``data=features data.source.path=<out> front_end=precomputed``.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import torch
from hydra.utils import instantiate
from omegaconf import OmegaConf
from torch.utils.data import DataLoader

from dynfly.data import schema
from dynfly.data.features import FeaturesWriter
from dynfly.data.source import SPLITS, check_split
from dynfly.front_ends.base import FrontEnd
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
    """Write ``front_end``'s context and predicted target for every sample of ``splits`` of ``source`` to ``out``."""
    front_end = front_end.eval()
    writer = FeaturesWriter(out, horizon=horizon, info=info)
    for split in splits:
        check_split(split)
        ds = source.dataset(split, horizon, history, 1.0)
        if len(ds) == 0:
            log.warning("export_features: split %s of source %s has no samples; skipped", split, source.name)
            continue
        episodes = getattr(ds, "episodes", None) or source.episodes(split)
        # a features dataset names its episodes itself; a source without any names them by index, as far as seen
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


def main(argv: list[str] | None = None) -> Path:
    args = OmegaConf.from_cli(list(sys.argv[1:] if argv is None else argv))
    for key in ("ckpt_path", "out"):
        if args.get(key) is None:
            raise SystemExit(f"dynfly.export_features: {key}=... is required")
    ckpt_path, out = str(args.pop("ckpt_path")), str(args.pop("out"))
    splits = args.pop("splits", None)
    batch_size = int(args.pop("batch_size", 256))
    layer = MotionLayer.from_checkpoint(ckpt_path, with_front_end=True)
    cfg = OmegaConf.merge(OmegaConf.create(layer.config), args)
    if "data" not in cfg or "source" not in cfg.data:
        raise SystemExit(
            "dynfly.export_features: the checkpoint's config has no data.source to read samples from"
        )
    source = instantiate(cfg.data.source)
    if splits is None:
        splits = list(SPLITS)
    elif isinstance(splits, str):
        splits = [s.strip() for s in splits.split(",") if s.strip()]
    path = export_features(
        layer.front_end,  # type: ignore[arg-type]  # loaded with_front_end=True
        source,
        out,
        [str(s) for s in splits],
        horizon=int(cfg.horizon),
        history=int(cfg.data.get("history", 4)),
        batch_size=batch_size,
        info={"checkpoint": ckpt_path, "source": getattr(source, "name", "")},
    )
    print(f"dynfly.export_features: wrote {path}")
    return path


if __name__ == "__main__":
    main()
