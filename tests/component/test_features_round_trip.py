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


class _NoEpisodeSource:
    """A source whose dataset has no episode records: six samples of episodes 0, 0, 1, 1, 2, 2."""

    name = "no-episodes"

    def dataset(self, split, horizon, history, fraction=1.0):
        return [
            {
                schema.WAYPOINTS: torch.full((horizon, 3), float(i)),
                schema.TARGET: torch.full((3,), float(i)),
                schema.EPISODE: torch.tensor(i // 2),
                schema.FRAME: torch.tensor(i % 2),
            }
            for i in range(6)
        ]

    def episodes(self, split):
        return []


class _TargetFrontEnd(torch.nn.Module):
    """Context = the batch's target twice, target = the batch's target (its ``pred_target`` where it has one)."""

    def forward(self, batch):
        from dynfly.types import Intent

        target = batch.get(schema.PRED_TARGET, batch[schema.TARGET])
        return Intent(target.repeat(1, 2), target)


def test_export_names_episodes_by_index_across_batches(tmp_path):
    """Without episode records, a later batch's higher episode index gets its own name (not an IndexError)."""
    from dynfly.export_features import export_features

    out = export_features(
        _TargetFrontEnd(), _NoEpisodeSource(), tmp_path / "f", ["train"], 7, 4, batch_size=2
    )
    ds = FeaturesSource(out).dataset("train", 7, 4)
    assert ds.episode_ids == ["0", "1", "2"]
    assert ds.tensors[schema.EPISODE].tolist() == [0, 0, 1, 1, 2, 2]


def test_export_of_features_keeps_their_episode_ids(tmp_path):
    """Re-exporting a features folder keeps its episode names (the ids data.fraction ranks), not indexes."""
    from dynfly.data.features import FeaturesWriter
    from dynfly.export_features import export_features

    writer = FeaturesWriter(tmp_path / "a", horizon=7)
    wp = torch.randn(4, 7, 3)
    batch = {
        schema.CONTEXT: torch.randn(4, 6),
        schema.PRED_TARGET: torch.randn(4, 3),
        schema.WAYPOINTS: wp,
        schema.TARGET: wp[:, 4],
        schema.EPISODE: torch.tensor([0, 1, 1, 2]),
        schema.FRAME: torch.arange(4),
    }
    writer.add("train", batch, ["ep/x", "ep/y", "ep/z"])
    first = FeaturesSource(writer.close())
    out = export_features(_TargetFrontEnd(), first, tmp_path / "b", ["train"], 7, 4, batch_size=3)
    again = FeaturesSource(out).dataset("train", 7, 4)
    assert again.episode_ids == ["ep/x", "ep/y", "ep/z"]
    assert again.tensors[schema.EPISODE].tolist() == [0, 1, 1, 2]
    # the front-end's intent is written, never the expert's target (the precomputed front-end would read it back)
    torch.testing.assert_close(again.tensors[schema.PRED_TARGET], batch[schema.PRED_TARGET])
    torch.testing.assert_close(again.tensors[schema.CONTEXT], batch[schema.PRED_TARGET].repeat(1, 2))
    torch.testing.assert_close(again.tensors[schema.TARGET], wp[:, 4])
    assert not torch.allclose(again.tensors[schema.PRED_TARGET], again.tensors[schema.TARGET])


class _SyntheticSource:
    """One hand-made episode (tests/synthetic_batch.py) as every split: 31 samples with depth and history."""

    name = "synthetic"

    def __init__(self) -> None:
        from synthetic_batch import make_episode

        self.episode = make_episode()

    def dataset(self, split, horizon, history, fraction=1.0):
        from dynfly.data.episode import EpisodeDataset

        return EpisodeDataset([self.episode], horizon=horizon, history=history)

    def episodes(self, split):
        return [self.episode]


def test_a_direct_export_runs_a_training_mode_front_end_in_eval_mode(tmp_path: Path) -> None:
    """export_features() given a front-end still in training mode (straight from a fit) applied its history
    dropout: each export hid the history of a different half of the samples, so the features differed from run
    to run and from what the front-end computes at inference."""
    from dynfly.export_features import export_features
    from dynfly.front_ends.longfly import LongFlyFrontEnd

    torch.manual_seed(0)
    source = _SyntheticSource()
    front_end = LongFlyFrontEnd(context_dim=16, hidden_dim=32, history_dropout=0.5)
    contexts = []
    for name in ("a", "b"):
        front_end.train()
        out = export_features(front_end, source, tmp_path / name, ["train"], 7, 4, batch_size=8)
        assert front_end.training  # the caller's module is left in its own mode
        contexts.append(FeaturesSource(out).dataset("train", 7, 4).tensors[schema.CONTEXT])
    ds = source.dataset("train", 7, 4)
    batch = torch.utils.data.default_collate([ds[i] for i in range(len(ds))])
    with torch.no_grad():
        expected = front_end.eval()(batch).context
        front_end.train()
        dropped = front_end(batch).context  # the history dropout does change this front-end's context
    assert not torch.allclose(dropped, expected)
    torch.testing.assert_close(contexts[0], contexts[1], rtol=0, atol=0)
    torch.testing.assert_close(contexts[0], expected, rtol=1e-5, atol=1e-6)
