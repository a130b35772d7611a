"""The loss's SmoothL1 ``beta`` reaches every SmoothL1 term, and every weight, ``fm`` included, refuses a negative value."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from dynfly.errors import ConfigError
from dynfly.motion.losses import DynamicAwareLoss

BETA = 0.25
#: SmoothL1 at beta = 0.25: 0.1 is quadratic (0.5 * 0.1^2 / 0.25), 1.0 linear (1.0 - 0.5 * 0.25)
SMALL_ERROR, LARGE_ERROR = 0.5 * 0.1**2 / BETA, 1.0 - 0.5 * BETA
#: every weight of the loss config (the names of conf/loss/dyn.yaml that weigh a term or a penalty)
WEIGHTS = ("fm", "pos", "vel", "acc", "head", "tar", "alpha", "vel_bound", "acc_bound")


def test_beta_sets_the_smooth_l1_transition_of_pos_vel_and_tar_by_hand() -> None:
    """A dropped ``beta=self.beta`` in one term (vel) computed it at torch's default beta = 1: 0.005 and 0.5 for
    errors of 0.1 and 1.0 instead of 0.02 and 0.875."""
    expert = torch.zeros(1, 2, 3, dtype=torch.float64)
    pred = torch.tensor([[[0.0, 0.0, 0.0], [0.1, 1.0, 0.0]]], dtype=torch.float64)
    target = torch.zeros(1, 3, dtype=torch.float64)  # anchored at r = min(4, 1) = 1
    terms = DynamicAwareLoss(beta=BETA).terms(pred, expert, target)
    # v_hat = (0.1, 1.0, 0) against 0; y_hat_1 = (0.1, 1.0, 0) against g = 0; 6 position coordinates
    assert terms["pos"].item() == pytest.approx((SMALL_ERROR + LARGE_ERROR) / 6, abs=1e-12)
    assert terms["vel"].item() == pytest.approx((SMALL_ERROR + LARGE_ERROR) / 3, abs=1e-12)
    assert terms["tar"].item() == pytest.approx((SMALL_ERROR + LARGE_ERROR) / 3, abs=1e-12)


def test_beta_reaches_every_smooth_l1_term_against_torch() -> None:
    """Each SmoothL1 term (pos, vel, the SmoothL1 part of acc, tar) equals ``F.smooth_l1_loss(..., beta=0.25)`` on
    errors straddling the transition; a term left at beta = 1 differs."""
    gen = torch.Generator().manual_seed(11)
    expert = torch.randn(3, 7, 3, generator=gen, dtype=torch.float64).cumsum(dim=1)
    pred = expert + 0.3 * torch.randn(expert.shape, generator=gen, dtype=torch.float64).cumsum(dim=1)
    target = torch.randn(3, 3, generator=gen, dtype=torch.float64)
    loss = DynamicAwareLoss(beta=BETA)
    terms = loss.terms(pred, expert, target)
    v_hat, v_exp = pred.diff(dim=1), expert.diff(dim=1)
    a_hat, a_exp = v_hat.diff(dim=1), v_exp.diff(dim=1)
    expected = {
        "pos": F.smooth_l1_loss(pred, expert, beta=BETA),
        "vel": F.smooth_l1_loss(v_hat, v_exp, beta=BETA),
        "acc": F.smooth_l1_loss(a_hat, a_exp, beta=BETA) + 0.1 * a_hat.pow(2).sum(-1).mean(),
        "tar": F.smooth_l1_loss(pred[:, 4], target, beta=BETA),
    }
    for name, value in expected.items():
        torch.testing.assert_close(terms[name], value, atol=1e-12, rtol=0, msg=name)
        default_beta = DynamicAwareLoss().terms(pred, expert, target)[name]
        assert abs(default_beta.item() - value.item()) > 1e-3, name  # the case tells the two betas apart


@pytest.mark.parametrize("name", WEIGHTS)
def test_a_negative_weight_is_refused_naming_it(name: str) -> None:
    """A weight left out of the validation (e.g. ``fm``, passed in by the flow head) accepted ``loss.fm=-1``, which
    trains the flow-matching term upside down."""
    with pytest.raises(ConfigError, match=rf"^loss\.{name}=-1\.0: weights must be >= 0$"):
        DynamicAwareLoss(**{name: -1.0})
