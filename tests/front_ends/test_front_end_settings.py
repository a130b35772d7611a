"""Value checks that front-end settings reach the code they configure."""

from __future__ import annotations

import pytest
import torch

from dynfly.front_ends import spatialfly
from dynfly.front_ends.encoders import InstructionEncoder
from dynfly.front_ends.spatialfly import SpatialFlyFrontEnd


def test_mean_pooling_ignores_padding() -> None:
    """Guards mean pooling dividing by the padded length (or averaging padding tokens in)."""
    torch.manual_seed(0)
    encoder = InstructionEncoder(16, vocab=32, pooling="mean")
    with torch.no_grad():
        encoder.empty.fill_(3.0)
        _, _, short = encoder(torch.tensor([[5, 6]]))
        _, padding, long = encoder(torch.tensor([[5, 6, 0, 0, 0]]))
        expected = encoder.embed.weight[[5, 6]].mean(0)
    assert padding.tolist() == [[False, False, True, True, True]]
    torch.testing.assert_close(short[0], expected)
    torch.testing.assert_close(long[0], expected)


def test_depth_kind_reaches_lift_depth(
    batch: dict[str, torch.Tensor], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Guards forward() lifting depth as 'planar' whatever depth_kind the front end was built with."""
    fe = SpatialFlyFrontEnd(context_dim=32, hidden_dim=32, depth_kind="perspective").eval()
    kinds: list[str] = []
    original = spatialfly.lift_depth

    def spy(*args: object, **kwargs: object) -> torch.Tensor:
        kinds.append(str(kwargs.get("kind", args[2] if len(args) > 2 else "planar")))
        return original(*args, **kwargs)

    monkeypatch.setattr(spatialfly, "lift_depth", spy)
    with torch.no_grad():
        fe(batch)
    assert kinds == ["perspective"]
