"""MotionLayer.from_checkpoint rebuilds the head (and front-end) of a checkpoint and matches the trained module."""

from __future__ import annotations

import math

import pytest
import torch
from ckpt_factory import make_checkpoint

from dynfly.data import schema
from dynfly.geometry import world_to_body
from dynfly.motion_layer import MotionLayer
from dynfly.types import Intent

DATA = ["data=openuav", "data.source.root=unused"]


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory):
    torch.set_num_threads(1)
    path = tmp_path_factory.mktemp("ckpt") / "dit.ckpt"
    return make_checkpoint(path, [*DATA, "front_end=longfly", "head=spline_dit", "loss=dyn"])


def test_generate_matches_the_trained_module(ckpt):
    path, module = ckpt
    layer = MotionLayer.from_checkpoint(path)
    assert layer.front_end is None and layer.horizon == 7 and layer.context_dim == 16
    context, target = torch.randn(3, 16), torch.tensor([[5.0, 1.0, 0.0]]).repeat(3, 1)
    noise = torch.randn(3, 8, 3)
    module.eval()
    expected = module.head.generate(Intent(context, target), steps=4, noise=noise)
    got = layer.generate(context, target, steps=4, noise=noise)
    torch.testing.assert_close(got, expected)
    assert got.shape == (3, 7, 3)


def test_plan_uses_the_checkpoint_front_end(ckpt):
    from synthetic_batch import make_batch

    path, module = ckpt
    layer = MotionLayer.from_checkpoint(path, with_front_end=True)
    batch = make_batch(4)
    noise = torch.randn(4, 8, 3)
    module.eval()
    with torch.no_grad():
        expected = module.head.generate(module.front_end(batch).detached_target(), noise=noise)
    torch.testing.assert_close(layer.plan(batch, noise=noise), expected)
    with pytest.raises(ValueError, match="with_front_end=True"):
        MotionLayer.from_checkpoint(path).plan(batch)


def test_to_world_inverts_the_body_frame():
    yaw = torch.tensor([0.3, -2.0])
    quat = torch.stack([torch.zeros(2), torch.zeros(2), torch.sin(yaw / 2), torch.cos(yaw / 2)], -1)
    position = torch.tensor([[10.0, 5.0, -20.0], [0.0, -3.0, -8.0]])
    body = torch.randn(2, 7, 3)
    world = MotionLayer.to_world(body, position, quat)
    torch.testing.assert_close(world_to_body(world, position, quat), body, atol=1e-5, rtol=1e-5)
    # yaw 90 deg: body forward (1, 0, 0) is east in NED
    q90 = torch.tensor([[0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]])
    east = MotionLayer.to_world(torch.tensor([[[1.0, 0.0, 0.0]]]), torch.zeros(1, 3), q90)
    torch.testing.assert_close(east, torch.tensor([[[0.0, 1.0, 0.0]]]), atol=1e-6, rtol=0)


def test_bad_checkpoints(tmp_path):
    with pytest.raises(FileNotFoundError, match="ckpt_path="):
        MotionLayer.from_checkpoint(tmp_path / "none.ckpt")
    torch.save({"state_dict": {}}, tmp_path / "bare.ckpt")
    with pytest.raises(ValueError, match="no 'dynfly_config'"):
        MotionLayer.from_checkpoint(tmp_path / "bare.ckpt")
    assert schema.CONTEXT == "context"


def test_the_package_exposes_motion_layer_lazily():
    import subprocess
    import sys

    import dynfly

    assert dynfly.MotionLayer is MotionLayer
    probe = "import sys, dynfly; print('torch' in sys.modules)"
    assert (
        subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True).stdout.strip()
        == "False"
    )


def test_a_front_end_whose_pretrained_file_is_gone_loads_from_the_checkpoint(tmp_path):
    """A run started from ``front_end.checkpoint=pre.ckpt`` stores that path in its config: rebuilding the front-end
    tried to read the file again and failed once it was moved or deleted, although the run's own checkpoint holds
    every front-end weight."""
    pre, _ = make_checkpoint(
        tmp_path / "pre.ckpt", [*DATA, "front_end=longfly", "head=spline_dit", "loss=dyn"], seed=0
    )
    path, module = make_checkpoint(
        tmp_path / "run.ckpt",
        [*DATA, "front_end=longfly", f"front_end.checkpoint={pre}", "head=spline_dit", "loss=dyn"],
        seed=1,
    )
    pretrained = torch.load(pre, map_location="cpu", weights_only=False)["state_dict"]
    pre.unlink()
    layer = MotionLayer.from_checkpoint(path, with_front_end=True)
    assert layer.front_end is not None
    loaded, trained = layer.front_end.state_dict(), module.front_end.state_dict()
    assert set(loaded) == set(trained)
    for key, value in trained.items():
        torch.testing.assert_close(loaded[key], value, rtol=0, atol=0)
    key = next(k for k, v in trained.items() if v.is_floating_point())
    assert not torch.equal(loaded[key], pretrained[f"front_end.{key}"])  # the run's weights, not the start's
