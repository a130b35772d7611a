"""LongFly's ``history_dropout`` hides the history of that fraction of training samples, and of none at eval."""

from __future__ import annotations

import torch

from dynfly.data import schema
from dynfly.front_ends.longfly import LongFlyFrontEnd
from synthetic_batch import make_batch

SMALL = {"context_dim": 32, "hidden_dim": 32, "heads": 4}
#: copies of the 32-sample batch: 3200 draws, the hidden fraction's std ~0.008
REPEATS = 100


def _kept_or_hidden(
    out: torch.Tensor, kept: torch.Tensor, hidden: torch.Tensor, atol: float = 1e-5
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per sample: whether ``out`` equals the output with the history kept, and with it hidden."""
    close = lambda a, b: ((a - b).abs() <= atol).all(dim=-1)  # noqa: E731
    return close(out, kept), close(out, hidden)


def test_history_dropout_hides_that_fraction_of_histories_in_training() -> None:
    """An inverted comparison (``rand < p`` kept the history) hid 1 - p of the histories: p = 0.1 hid 90 %, and
    p = 1e-9 hid every one. Each training sample's context is either its eval-mode context (history kept) or its
    context with an all-False history mask (hidden); the hidden fraction is p."""
    torch.set_num_threads(1)
    base = make_batch(size=(8, 8))  # small views: the draws, not the convolutions, are under test
    torch.manual_seed(0)
    fe = LongFlyFrontEnd(**SMALL, history_dropout=0.25)
    blank = {**base, schema.HISTORY_MASK: torch.zeros_like(base[schema.HISTORY_MASK])}
    with torch.no_grad():
        fe.eval()
        kept, hidden = fe(base).context, fe(blank).context
        torch.testing.assert_close(fe(base).context, kept, rtol=0, atol=0)  # no dropout at eval
        informative = (kept - hidden).abs().amax(dim=-1) > 1e-3  # samples that have a history at all
        assert informative.sum() >= 28
        fe.train()
        big = {k: v.repeat(REPEATS, *([1] * (v.dim() - 1))) for k, v in base.items()}
        torch.manual_seed(1)
        out = fe(big).context
    is_kept, is_hidden = _kept_or_hidden(out, kept.repeat(REPEATS, 1), hidden.repeat(REPEATS, 1))
    mask = informative.repeat(REPEATS)
    assert (is_kept ^ is_hidden)[mask].all()  # whole histories hidden or kept, nothing in between
    fraction = is_hidden[mask].float().mean().item()
    assert abs(fraction - 0.25) < 0.03, fraction

    tiny = LongFlyFrontEnd(**SMALL, history_dropout=1e-9)
    tiny.load_state_dict(fe.state_dict())
    with torch.no_grad():
        torch.manual_seed(2)
        almost_never = tiny.train()(base).context
    torch.testing.assert_close(almost_never, kept, atol=1e-5, rtol=0)
