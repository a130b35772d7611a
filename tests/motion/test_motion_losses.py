"""Every dynamic-aware loss term against a hand-computed case and a NumPy reference; the configs' weights."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.utils import instantiate

from dynfly.motion.losses import DynamicAwareLoss
from helpers import CONF_DIR

EPS = 1e-6


def _hand_case() -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One sample, T = 3: the prediction turns right by 1 m at the last step, the expert goes straight."""
    pred = torch.tensor([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 1.0, 0.0]]], dtype=torch.float64)
    expert = torch.tensor([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]]], dtype=torch.float64)
    target = torch.tensor([[2.0, 0.5, 0.0]], dtype=torch.float64)  # anchored at r = min(4, 2) = 2
    return pred, expert, target


def test_terms_on_a_hand_computed_case() -> None:
    loss = DynamicAwareLoss(vel_max=1.2, acc_max=0.5, vel_bound=1.0, acc_bound=2.0)
    terms = loss.terms(*_hand_case())
    # SmoothL1(beta=1): an error of 1 costs |1| - 0.5 = 0.5, an error of 0.5 costs 0.5 * 0.5^2 = 0.125
    expected = {
        "pos": 0.5 / 9,  # one of 9 coordinates is off by 1
        "vel": 0.5 / 6,  # v_hat = (1,0,0), (1,1,0) vs (1,0,0) twice: one of 6 off by 1
        "acc": 0.5 / 3 + 0.1 * 1.0,  # a_hat = (0,1,0) vs 0; alpha * |a_hat|^2 = 0.1
        "head": 1 - 0.5 * (1 / (1 + EPS) ** 2 + 1 / ((math.sqrt(2) + EPS) * (1 + EPS))),
        "tar": 0.125 / 3,  # y_hat_2 = (2,1,0) vs g = (2,0.5,0)
        "vel_bound": (math.sqrt(2) - 1.2) ** 2 / 2,  # |v| = 1 (inside), sqrt 2 (above 1.2)
        "acc_bound": (1.0 - 0.5) ** 2,
    }
    assert set(terms) == set(expected)
    for name, value in expected.items():
        assert terms[name].item() == pytest.approx(value, abs=1e-12), name
    total = loss.total(terms, extra={"fm": torch.tensor(2.0, dtype=torch.float64)})
    weighted = (
        2.0 + expected["pos"] + 0.2 * expected["vel"] + 0.05 * expected["acc"] + 0.05 * expected["head"]
    )
    weighted += 0.1 * expected["tar"] + 1.0 * expected["vel_bound"] + 2.0 * expected["acc_bound"]
    assert total.item() == pytest.approx(weighted, abs=1e-12)


def _smooth_l1(x: np.ndarray) -> float:
    a = np.abs(x)
    return float(np.where(a < 1.0, 0.5 * a**2, a - 0.5).mean())


def test_terms_match_a_numpy_reference() -> None:
    rng = np.random.default_rng(3)
    pred = rng.normal(size=(4, 7, 3)).cumsum(axis=1)
    expert = rng.normal(size=(4, 7, 3)).cumsum(axis=1)
    target = rng.normal(size=(4, 3)) * 3
    terms = DynamicAwareLoss().terms(*(torch.from_numpy(a) for a in (pred, expert, target)))
    v_hat, v_exp = np.diff(pred, axis=1), np.diff(expert, axis=1)
    a_hat, a_exp = np.diff(v_hat, axis=1), np.diff(v_exp, axis=1)
    unit = lambda v: v / (np.linalg.norm(v, axis=-1, keepdims=True) + EPS)  # noqa: E731
    expected = {
        "pos": _smooth_l1(pred - expert),
        "vel": _smooth_l1(v_hat - v_exp),
        "acc": _smooth_l1(a_hat - a_exp) + 0.1 * (a_hat**2).sum(-1).mean(),
        "head": 1 - (unit(v_hat) * unit(v_exp)).sum(-1).mean(),
        "tar": _smooth_l1(pred[:, 4] - target),
    }
    assert set(terms) == set(expected)  # the bounds are off by default
    for name, value in expected.items():
        assert terms[name].item() == pytest.approx(value, abs=1e-10), name


def test_horizon_two_has_no_acceleration() -> None:
    pred = torch.tensor([[[0.0, 0.0, 0.0], [1.0, 1.0, 0.0]]])
    expert = torch.tensor([[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    target = torch.tensor([[1.0, 0.0, 0.0]])  # r = min(4, 1) = 1
    terms = DynamicAwareLoss(acc_max=1.0).terms(pred, expert, target)
    assert terms["acc"].item() == 0.0 and terms["acc_bound"].item() == 0.0
    assert terms["vel"].item() == pytest.approx(0.5 / 3)
    assert terms["tar"].item() == pytest.approx(0.5 / 3)
    assert terms["head"].item() == pytest.approx(1 - 1 / ((math.sqrt(2) + EPS) * (1 + EPS)), abs=1e-6)


def test_zero_weight_terms_are_reported_without_gradient() -> None:
    pred, expert, target = (t.float() for t in _hand_case())
    pred.requires_grad_(True)
    no_dyn = DynamicAwareLoss(vel=0.0, acc=0.0, head=0.0)
    out = no_dyn.compute(pred, expert, target, extra={"fm": torch.tensor(0.0)})
    assert out["vel"].item() == pytest.approx(0.5 / 6) and not out["vel"].requires_grad
    assert out["pos"].requires_grad
    assert out["loss"].item() == pytest.approx(0.5 / 9 + 0.1 * 0.125 / 3)
    out["loss"].backward()
    assert pred.grad is not None and torch.isfinite(pred.grad).all()


def test_compute_returns_terms_extra_and_loss() -> None:
    out = DynamicAwareLoss().compute(*_hand_case(), extra={"fm": torch.tensor(1.5, dtype=torch.float64)})
    assert set(out) == {"fm", "pos", "vel", "acc", "head", "tar", "loss"}
    assert out["fm"].item() == 1.5


def test_bad_settings_are_clear_errors() -> None:
    with pytest.raises(ValueError, match=r"loss\.vel=-0\.1: weights must be >= 0"):
        DynamicAwareLoss(vel=-0.1)
    with pytest.raises(ValueError, match=r"loss\.vel_bound=1\.0 needs loss\.vel_max"):
        DynamicAwareLoss(vel_bound=1.0)
    with pytest.raises(ValueError, match=r"loss\.acc_max=0\.0: an upper bound must be > 0"):
        DynamicAwareLoss(acc_max=0.0)
    with pytest.raises(ValueError, match=r"loss\.eps='small'"):
        DynamicAwareLoss(eps="small")  # type: ignore[arg-type]
    with pytest.raises(KeyError, match=r"no weight for term\(s\) \['ctrl'\]"):
        DynamicAwareLoss().total({"pos": torch.tensor(1.0)}, extra={"ctrl": torch.tensor(1.0)})
    with pytest.raises(
        ValueError, match=r"expert waypoints \(2, 6, 3\) do not match the prediction \(2, 7, 3\)"
    ):
        DynamicAwareLoss().terms(torch.zeros(2, 7, 3), torch.zeros(2, 6, 3), torch.zeros(2, 3))


@pytest.mark.parametrize(
    ("option", "dyn"),
    [
        ("dyn", (0.2, 0.05, 0.05)),
        ("no_dyn", (0.0, 0.0, 0.0)),
        ("weak_dyn", (0.1, 0.025, 0.025)),
        ("strong_dyn", (0.4, 0.1, 0.1)),
    ],
)
def test_loss_configs_hold_the_paper_variants(option: str, dyn: tuple[float, float, float]) -> None:
    GlobalHydra.instance().clear()
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF_DIR)):
        cfg = compose(config_name=None, overrides=[f"+loss={option}"])
    GlobalHydra.instance().clear()
    loss = instantiate(cfg.loss)
    assert isinstance(loss, DynamicAwareLoss)
    assert (loss.vel, loss.acc, loss.head) == dyn
    assert (loss.fm, loss.pos, loss.tar, loss.alpha, loss.eps) == (1.0, 1.0, 0.1, 0.1, 1e-6)
    assert (loss.vel_max, loss.acc_max, loss.vel_bound, loss.acc_bound) == (None, None, 0.0, 0.0)
    assert loss == DynamicAwareLoss(vel=dyn[0], acc=dyn[1], head=dyn[2])


@pytest.mark.parametrize("pred_dtype", [torch.float32, torch.bfloat16])
def test_terms_under_autocast_are_the_float32_terms(pred_dtype: torch.dtype) -> None:
    """bf16-mixed: every term (finite differences, heading, bounds) is computed in float32 on float32-cast inputs,
    gradients included."""
    gen = torch.Generator().manual_seed(5)
    expert = (torch.randn(4, 9, 3, generator=gen) * 2).cumsum(dim=1)
    pred = expert + 0.05 * torch.randn(expert.shape, generator=gen)
    target = expert[:, 4].clone()
    loss = DynamicAwareLoss(vel_max=1.0, acc_max=0.5, vel_bound=0.1, acc_bound=0.1)
    leaf = pred.to(pred_dtype).requires_grad_()
    ref_leaf = leaf.detach().float().requires_grad_()
    expected = loss.compute(ref_leaf, expert, target)
    expected["loss"].backward()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = loss.compute(leaf, expert, target)
    assert set(out) == set(expected)
    for name, value in out.items():
        assert value.dtype == torch.float32 and torch.equal(value, expected[name]), name
    out["loss"].backward()
    assert leaf.grad.dtype == pred_dtype
    assert torch.equal(leaf.grad, ref_leaf.grad.to(pred_dtype))
