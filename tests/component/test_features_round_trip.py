"""export_features over an OpenUAV tree -> data=features + front_end=precomputed -> train a head -> open loop."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch
from ckpt_factory import compose_config, make_checkpoint

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "data"))
from openuav_tree import straight, write_episode

from dynfly.build import build_front_end, build_head
from dynfly.data import schema
from dynfly.data.features import FeaturesSource
from dynfly.data.openuav import OpenUAVSource
from dynfly.export_features import main as export_features_main
from dynfly.motion_layer import MotionLayer


def _tree(root: Path) -> None:
    c, s = np.cos(np.pi / 8), np.sin(np.pi / 8)
    rels = [
        write_episode(
            root,
            "NewYorkCity",
            "a",
            *straight(60, np.zeros(3) - [0, 0, 10], np.array([1.0, 0, 0]), [0, 0, 0, 1]),
            [59, 0, -10],
        ),
        write_episode(
            root,
            "NewYorkCity",
            "b",
            *straight(60, np.zeros(3) - [0, 0, 10], np.array([0.7, 0.7, 0]), [0, 0, s, c]),
            [40, 40, -10],
        ),
    ]
    import json

    train = [{"json": str(r), "frame": f} for r in rels for f in range(11)]
    (root / "trainset.json").write_text(json.dumps(train))
    (root / "seen_valset.json").write_text(json.dumps(train[::3]))
    (root / "unseen_valset.json").write_text(json.dumps([]))


def test_export_train_evaluate_round_trip(tmp_path):
    torch.set_num_threads(1)
    _tree(tmp_path / "uav")
    data = ["data=openuav", f"data.source.root={tmp_path / 'uav'}"]
    ckpt, _ = make_checkpoint(
        tmp_path / "oracle.ckpt", [*data, "front_end=oracle", "head=mlp", "loss=no_dyn"]
    )
    out = export_features_main([f"ckpt_path={ckpt}", f"out={tmp_path / 'feat'}", "splits=train,test_seen"])

    features = FeaturesSource(out)
    train = features.dataset("train", 7, 4)
    direct = OpenUAVSource(tmp_path / "uav").dataset("train", 7, 4)
    assert len(train) == len(direct) == 22 and features.splits == ["test_seen", "train"]
    batch = torch.utils.data.default_collate([direct[i] for i in range(len(direct))])
    fe = MotionLayer.from_checkpoint(ckpt, with_front_end=True).front_end
    with torch.no_grad():
        torch.testing.assert_close(train.tensors[schema.CONTEXT], fe(batch).context)
    torch.testing.assert_close(train.tensors[schema.WAYPOINTS], batch[schema.WAYPOINTS])

    # train a head on the features alone
    cfg = compose_config(
        [
            "size.hidden_dim=32",
            "size.context_dim=16",
            "data=features",
            f"data.source.path={out}",
            "front_end=precomputed",
            "head=mlp",
            "loss=no_dyn",
        ]
    )
    torch.manual_seed(0)
    pre, head = build_front_end(cfg), build_head(cfg)
    loader = torch.utils.data.DataLoader(train, batch_size=22)
    test = next(iter(torch.utils.data.DataLoader(features.dataset("test_seen", 7, 4), batch_size=64)))

    def open_loop_error() -> float:
        with torch.no_grad():
            pred = head.generate(pre(test))
        return float((pred - test[schema.WAYPOINTS]).norm(dim=-1).mean())

    before = open_loop_error()
    opt = torch.optim.Adam(head.parameters(), lr=3e-3)
    for _ in range(60):
        for b in loader:
            opt.zero_grad()
            head.loss(pre(b), b[schema.WAYPOINTS])["loss"].backward()
            opt.step()
    after = open_loop_error()
    assert after < 0.3 * before, (before, after)
