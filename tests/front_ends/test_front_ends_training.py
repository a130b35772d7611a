"""Each learned front-end's predicted target approaches the expert's when trained; context shapes; any H x W."""

from __future__ import annotations

import pytest
import torch

from dynfly.data import schema
from dynfly.front_ends.longfly import LongFlyFrontEnd
from dynfly.front_ends.oracle import OracleFrontEnd
from dynfly.front_ends.spatialfly import SpatialFlyFrontEnd
from synthetic_batch import make_batch

SMALL = {"context_dim": 32, "hidden_dim": 32, "heads": 4}
LEARNED = {"longfly": LongFlyFrontEnd, "spatialfly": SpatialFlyFrontEnd}


def target_error(front_end, batch) -> float:
    with torch.no_grad():
        return float((front_end(batch).target - batch[schema.TARGET]).norm(dim=-1).mean())


@pytest.mark.parametrize("name", sorted(LEARNED))
def test_intent_error_falls(name, batch):
    torch.manual_seed(0)
    fe = LEARNED[name](**SMALL)
    opt = torch.optim.Adam(fe.parameters(), lr=3e-3)
    before = target_error(fe, batch)
    for _ in range(40):
        terms = fe.loss(fe(batch), batch)
        assert set(terms) == {"intent"}
        opt.zero_grad()
        terms["intent"].backward()
        opt.step()
    after = target_error(fe, batch)
    # both start from the mean of their candidate targets (already near the expert's 5 m step ahead)
    assert after < 0.8 * before and after < 0.35, (before, after)


@pytest.mark.parametrize("name", sorted(LEARNED))
def test_intent_loss_weight_and_kind(name, batch):
    torch.manual_seed(0)
    a = LEARNED[name](**SMALL, intent_weight=1.0, intent_loss="smooth_l1")
    b = LEARNED[name](**SMALL, intent_weight=0.25, intent_loss="smooth_l1")
    b.load_state_dict(a.state_dict())
    ia = a(batch)
    la, lb = a.loss(ia, batch)["intent"], b.loss(b(batch), batch)["intent"]
    expected = torch.nn.functional.smooth_l1_loss(ia.target, batch[schema.TARGET])
    torch.testing.assert_close(la, expected)
    torch.testing.assert_close(lb, 0.25 * expected)
    assert LEARNED[name](**SMALL, intent_weight=0.0).loss(ia, batch) == {}
    with pytest.raises(ValueError, match="intent_loss"):
        LEARNED[name](**SMALL, intent_loss="l2")


@pytest.mark.parametrize("name", sorted(LEARNED))
def test_context_shapes_and_any_view_size(name):
    torch.manual_seed(0)
    odd = make_batch(n=3, size=(12, 20))
    pooled = LEARNED[name](**SMALL)(odd)
    tokens = LEARNED[name](**SMALL, tokens=5, context_tokens=True)(odd)
    assert pooled.context.shape == (3, 32) and pooled.target.shape == (3, 3)
    assert tokens.context.shape == (3, 5, 32)
    assert torch.isfinite(tokens.context).all() and torch.isfinite(tokens.target).all()


def test_oracle_target_is_expert_plus_noise(batch):
    torch.manual_seed(0)
    exact = OracleFrontEnd(context_dim=32)(batch)
    torch.testing.assert_close(exact.target, batch[schema.TARGET])
    assert OracleFrontEnd(context_dim=32).loss(exact, batch) == {}
    big = {k: v.repeat(100, *([1] * (v.dim() - 1))) for k, v in batch.items()}
    noisy = OracleFrontEnd(context_dim=32, target_noise=0.5).eval()(big)  # noise at eval too
    err = noisy.target - big[schema.TARGET]
    assert abs(float(err.std()) - 0.5) < 0.03 and abs(float(err.mean())) < 0.03
    with pytest.raises(ValueError, match="target_noise"):
        OracleFrontEnd(target_noise=-1.0)


def test_oracle_context_trains(batch):
    """A linear probe on the oracle's context regresses the expert waypoints better after training."""
    torch.manual_seed(0)
    fe = OracleFrontEnd(context_dim=32)
    probe = torch.nn.Linear(32, 7 * 3)
    opt = torch.optim.Adam([*fe.parameters(), *probe.parameters()], lr=3e-3)
    expert = batch[schema.WAYPOINTS].flatten(1)

    def loss():
        return torch.nn.functional.mse_loss(probe(fe(batch).context), expert)

    with torch.no_grad():
        before = float(loss())
    for _ in range(40):
        opt.zero_grad()
        value = loss()
        value.backward()
        opt.step()
    with torch.no_grad():
        assert float(loss()) < 0.3 * before


def test_empty_instruction_and_no_history_are_finite(batch):
    torch.manual_seed(0)
    b = dict(batch)
    b[schema.INSTRUCTION] = torch.zeros_like(batch[schema.INSTRUCTION])
    b[schema.HISTORY_MASK] = torch.zeros_like(batch[schema.HISTORY_MASK])
    for cls in (OracleFrontEnd, LongFlyFrontEnd, SpatialFlyFrontEnd):
        intent = cls(context_dim=32, hidden_dim=32)(b)
        assert torch.isfinite(intent.context).all() and torch.isfinite(intent.target).all()


def test_bad_instruction_ids_name_the_setting(batch):
    b = dict(batch)
    b[schema.INSTRUCTION] = batch[schema.INSTRUCTION].clone()
    b[schema.INSTRUCTION][0, 0] = 5000
    with pytest.raises(ValueError, match=r"front_end\.vocab=1024"):
        LongFlyFrontEnd(**SMALL)(b)


def test_too_long_instruction_names_the_encoder_limit_not_a_missing_setting(batch):
    """With instruction_layers > 0 the encoder has 64 learned word positions; the error says so (there is no
    ``front_end.max_words`` setting to change) and points at the tokenizer's length."""
    b = dict(batch)
    b[schema.INSTRUCTION] = torch.ones(batch[schema.INSTRUCTION].shape[0], 70, dtype=torch.long)
    with pytest.raises(ValueError, match=r"have 70 word ids, more than its 64 learned positions") as info:
        LongFlyFrontEnd(**SMALL, instruction_layers=1)(b)
    assert "max_words=" not in str(info.value) and "instruction_length" in str(info.value)


def test_waypoint_history_steps_carry_the_displacement_to_the_next_step():
    """Each past step is encoded with its position and its displacement to the next step; the current pose (the
    origin) follows the last one, and missing (masked, oldest) steps contribute zeros."""
    from dynfly.front_ends.encoders import WaypointHistoryEncoder

    encoder = WaypointHistoryEncoder(dim=8, history=3, heads=2, scale=10.0)
    seen = []
    encoder.step.register_forward_hook(lambda module, args, out: seen.append(args[0]))
    history = torch.tensor([[[0.0, 0.0, 0.0], [-20.0, 10.0, 0.0], [-10.0, 0.0, 0.0]]])
    mask = torch.tensor([[False, True, True]])
    encoder(history, mask)
    pos, disp, m = seen[0][0, :, :3], seen[0][0, :, 3:6], seen[0][0, :, 6]
    torch.testing.assert_close(pos, torch.tensor([[0.0, 0.0, 0.0], [-2.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]))
    torch.testing.assert_close(disp, torch.tensor([[0.0, 0.0, 0.0], [1.0, -1.0, 0.0], [1.0, 0.0, 0.0]]))
    torch.testing.assert_close(m, torch.tensor([0.0, 1.0, 1.0]))


def test_the_traveluav_intent_loss_by_hand():
    """L1 on the distance plus ``1 - cos`` on the direction: distances 5 and 10 against 5, both at cos 0.8."""
    from dynfly.front_ends.base import intent_loss

    pred = torch.tensor([[3.0, 4.0, 0.0], [6.0, 8.0, 0.0]])
    expert = torch.tensor([[0.0, 5.0, 0.0], [0.0, 5.0, 0.0]])
    torch.testing.assert_close(intent_loss(pred, expert), torch.tensor((0 + 5) / 2 + (0.2 + 0.2) / 2))
    torch.testing.assert_close(
        intent_loss(pred, expert, "smooth_l1"), torch.tensor((2.5 + 0.5 + 0 + 5.5 + 2.5 + 0) / 6)
    )
