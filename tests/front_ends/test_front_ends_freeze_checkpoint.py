"""freeze really freezes; front_end.* weights load from a dynfly checkpoint; the precomputed front-end checks D."""

from __future__ import annotations

import pytest
import torch

from dynfly.data import schema
from dynfly.front_ends.longfly import LongFlyFrontEnd
from dynfly.front_ends.oracle import OracleFrontEnd
from dynfly.front_ends.precomputed import PrecomputedFrontEnd
from dynfly.front_ends.spatialfly import SpatialFlyFrontEnd

SMALL = {"context_dim": 32, "hidden_dim": 32}


@pytest.mark.parametrize("cls", [OracleFrontEnd, LongFlyFrontEnd, SpatialFlyFrontEnd])
def test_frozen_weights_do_not_change(cls, batch):
    torch.manual_seed(0)
    fe = cls(**SMALL, freeze=True)
    probe = torch.nn.Linear(32, 3)
    before = {k: v.clone() for k, v in fe.state_dict().items()}
    assert not any(p.requires_grad for p in fe.parameters())
    fe.train()
    assert not fe.training  # stays in eval mode
    opt = torch.optim.Adam([*fe.parameters(), *probe.parameters()], lr=1e-2)
    intent = fe(batch)
    loss = probe(intent.context).pow(2).mean() + sum(fe.loss(intent, batch).values(), torch.zeros(()))
    loss.backward()
    opt.step()
    assert all(p.grad is None for p in fe.parameters())
    for k, v in fe.state_dict().items():
        torch.testing.assert_close(v, before[k], rtol=0, atol=0)
    assert probe.weight.grad is not None


def _checkpoint(tmp_path, front_end, name="run.ckpt"):
    state = {f"front_end.{k}": v for k, v in front_end.state_dict().items()}
    state["head.net.weight"] = torch.zeros(2, 2)
    path = tmp_path / name
    torch.save({"state_dict": state, "dynfly_config": {"front_end": {}}}, path)
    return path


@pytest.mark.parametrize("cls", [OracleFrontEnd, LongFlyFrontEnd, SpatialFlyFrontEnd])
def test_checkpoint_loads_front_end_weights(cls, batch, tmp_path):
    torch.manual_seed(1)
    trained = cls(**SMALL).eval()
    path = _checkpoint(tmp_path, trained)
    torch.manual_seed(2)
    fresh = cls(**SMALL).eval()
    loaded = cls(**SMALL, checkpoint=str(path)).eval()
    for k, v in trained.state_dict().items():
        torch.testing.assert_close(loaded.state_dict()[k], v, rtol=0, atol=0)
    with torch.no_grad():
        torch.testing.assert_close(loaded(batch).context, trained(batch).context)
        assert not torch.allclose(fresh(batch).context, trained(batch).context)


def test_checkpoint_errors_name_the_setting(tmp_path):
    with pytest.raises(FileNotFoundError, match=r"front_end\.checkpoint="):
        LongFlyFrontEnd(**SMALL, checkpoint=str(tmp_path / "none.ckpt"))
    path = _checkpoint(tmp_path, LongFlyFrontEnd(**SMALL))
    with pytest.raises(ValueError, match=r"front_end\.checkpoint=.*do not fit.*checkpoint \(.*\) vs model"):
        LongFlyFrontEnd(context_dim=64, hidden_dim=32, checkpoint=str(path))
    headless = tmp_path / "head_only.ckpt"
    torch.save({"state_dict": {"head.w": torch.zeros(1)}}, headless)
    with pytest.raises(ValueError, match=r"no 'front_end\.\*' weights.*\['head'\]"):
        LongFlyFrontEnd(**SMALL, checkpoint=str(headless))


def test_checkpoint_then_freeze(batch, tmp_path):
    """Frozen after loading: the checkpoint's weights, not a fresh draw, are what stay fixed."""
    torch.manual_seed(1)
    trained = SpatialFlyFrontEnd(**SMALL).eval()
    path = _checkpoint(tmp_path, trained)
    torch.manual_seed(2)
    fe = SpatialFlyFrontEnd(**SMALL, checkpoint=str(path), freeze=True)
    assert not any(p.requires_grad for p in fe.parameters()) and not fe.training
    for k, v in trained.state_dict().items():
        torch.testing.assert_close(fe.state_dict()[k], v, rtol=0, atol=0)
    with torch.no_grad():
        torch.testing.assert_close(fe(batch).context, trained(batch).context)


def test_detach_target_setting():
    assert LongFlyFrontEnd(**SMALL).detach_target is True
    assert SpatialFlyFrontEnd(**SMALL, detach_target=False).detach_target is False
    assert PrecomputedFrontEnd(8).detach_target is True


def test_precomputed_passes_features_through():
    context, target = torch.randn(4, 3, 8), torch.randn(4, 3)
    batch = {schema.CONTEXT: context, schema.PRED_TARGET: target, schema.TARGET: torch.zeros(4, 3)}
    fe = PrecomputedFrontEnd(context_dim=8)
    intent = fe(batch)
    assert intent.context is context or torch.equal(intent.context, context)
    torch.testing.assert_close(intent.target, target)
    assert fe.loss(intent, batch) == {} and list(fe.parameters()) == []
    with pytest.raises(
        ValueError, match=r"front_end\.context_dim=16 but the precomputed context has shape \(4, 3, 8\)"
    ):
        PrecomputedFrontEnd(context_dim=16)(batch)
    with pytest.raises(KeyError, match="data=features"):
        fe({schema.TARGET: torch.zeros(4, 3)})
