"""What an export writes: the context shape of a pooled front-end's checkpoint and the random baseline's noise."""

from __future__ import annotations

import json
from pathlib import Path

import torch
from ckpt_factory import make_checkpoint

from dynfly import export as export_mod
from dynfly.heads import RandomHead
from dynfly.motion_layer import MotionLayer

DATA = ["data=openuav", "data.source.root=unused"]


def test_a_pooled_front_ends_checkpoint_exports_a_flat_context(tmp_path: Path) -> None:
    """A front-end with ``tokens`` set but ``context_tokens: false`` emits ``[B, D]``: the file's context is
    ``[B, D]`` (here D = 16) and the program matches eager generation on it."""
    path, _ = make_checkpoint(
        tmp_path / "pooled.ckpt", [*DATA, "front_end=longfly", "head=mlp", "loss=no_dyn"]
    )
    out = export_mod.main([f"ckpt_path={path}", f"out={tmp_path / 'm.pt2'}"])
    extra = {"dynfly.json": ""}
    program = torch.export.load(out, extra_files=extra).module()
    assert json.loads(extra["dynfly.json"])["inputs"]["context"] == ["B", 16]
    g = torch.Generator().manual_seed(4)
    context, target = torch.randn(3, 16, generator=g), torch.randn(3, 3, generator=g)
    expected = MotionLayer.from_checkpoint(path).generate(context, target)
    torch.testing.assert_close(program(context, target), expected, atol=1e-5, rtol=1e-4)


def test_the_random_baselines_noise_is_t_by_2() -> None:
    """The random baseline draws one horizontal direction per waypoint: its file's noise is ``[B, T, 2]``."""
    head = RandomHead(context_dim=16, horizon=7)
    assert export_mod.noise_shape(head) == (7, 2)
    layer = MotionLayer(head)
    context, target, noise = export_mod.example_inputs(layer, batch=3)
    assert context.shape == (3, 16) and target.shape == (3, 3) and noise.shape == (3, 7, 2)


def test_a_double_layer_exports_float32_weights_and_outputs(tmp_path: Path) -> None:
    """``dynfly.json`` says float32: a layer trained or loaded in float64 is written in float32, and the caller's
    layer keeps its own dtype."""
    from dynfly.heads import MLPHead

    layer = MotionLayer(MLPHead(context_dim=16, horizon=7)).double()
    path = export_mod.export(layer, tmp_path / "m.pt2")
    program = torch.export.load(path)
    assert {p.dtype for p in program.state_dict.values()} == {torch.float32}
    assert program.module()(torch.randn(2, 16), torch.randn(2, 3)).dtype == torch.float32
    assert next(layer.parameters()).dtype == torch.float64
