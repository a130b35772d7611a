"""Front-end building blocks against hand-computed values: rays of non-square views, depth normalisation,
masking of padded words and history, per-view embeddings of a view subset, geometry patch centres, the alignment
gate and the goal candidates."""

from __future__ import annotations

import math

import torch

from dynfly.data import schema
from dynfly.front_ends.encoders import (
    SEMANTIC_CLASSES,
    InstructionEncoder,
    PoseHistoryEncoder,
    SemanticEmbedding,
    SlotMemory,
    ViewEncoder,
    WaypointHistoryEncoder,
    normalise_depth,
)
from dynfly.front_ends.goal import CANDIDATE_STEP, DISTANCES, goal_candidates
from dynfly.front_ends.lifting import lift_depth, pixel_rays
from dynfly.front_ends.spatialfly import GatedAlignment, SemanticTokens, SpatialFlyFrontEnd

#: a history of four steps whose two oldest are missing (oldest first, as early frames have)
MASK = torch.tensor([[False, False, True, True]])


def _history(seed: int) -> torch.Tensor:
    """Past positions ``[1, 4, 3]``: the two valid (newest) steps fixed, the two masked ones drawn from ``seed``."""
    g = torch.Generator().manual_seed(seed)
    valid = torch.tensor([[[-4.0, 1.0, 0.5], [-2.0, 0.5, 0.0]]])
    return torch.cat([30.0 * torch.randn(1, 2, 3, generator=g), valid], dim=1)


def test_rays_of_a_non_square_view_centre_rows_on_the_height() -> None:
    """A 2 x 4 view (FOV 90 across its width, f = 2 px): rows are offset from the image height's centre and
    columns from the width's, both divided by the same focal length."""
    rays = pixel_rays(2, 4, 90.0)
    cols = torch.tensor([-1.5, -0.5, 0.5, 1.5]) / 2.0
    rows = torch.tensor([-0.5, 0.5]) / 2.0
    expected = torch.stack([torch.ones(2, 4), cols[None, :].expand(2, 4), rows[:, None].expand(2, 4)], dim=-1)
    torch.testing.assert_close(rays, expected)


def test_depth_beyond_the_range_normalises_to_one() -> None:
    """Depth is clamped to [0, DEPTH_MAX] before the log scale: far or infinite depth (sky) gives 1, not more."""
    depth = torch.tensor([-1.0, 0.0, 9.0, schema.DEPTH_MAX, 3 * schema.DEPTH_MAX, math.inf])
    expected = torch.tensor([0.0, 0.0, math.log(10.0) / math.log1p(schema.DEPTH_MAX), 1.0, 1.0, 1.0])
    torch.testing.assert_close(normalise_depth(depth), expected)


def test_attention_pooling_weighs_only_the_words() -> None:
    """Attention pooling is a softmax of the per-word scores over the words alone: trailing padding changes
    neither the weights nor the pooled vector."""
    torch.manual_seed(0)
    encoder = InstructionEncoder(16, vocab=32, pooling="attention").eval()
    with torch.no_grad():
        _, _, short = encoder(torch.tensor([[5, 6, 7]]))
        _, _, padded = encoder(torch.tensor([[5, 6, 7, 0, 0, 0]]))
        words = encoder.embed.weight[[5, 6, 7]]
        weights = torch.softmax(encoder.score(words).squeeze(-1), dim=0)
        expected = (weights[:, None] * words).sum(0)
    torch.testing.assert_close(short[0], expected)
    torch.testing.assert_close(padded[0], expected)


def test_instruction_layers_ignore_trailing_padding() -> None:
    """With transformer layers, words keep their positions 0, 1, ... and never attend to padding: an instruction
    pools to the same vector with and without trailing padding, for both poolings."""
    for pooling in ("mean", "attention"):
        torch.manual_seed(0)
        encoder = InstructionEncoder(16, vocab=32, layers=1, heads=2, pooling=pooling, max_words=8).eval()
        with torch.no_grad():
            short = encoder(torch.tensor([[5, 6, 7]]))[2]
            padded = encoder(torch.tensor([[5, 6, 7, 0, 0]]))[2]
        torch.testing.assert_close(padded, short, atol=1e-5, rtol=1e-5)


def test_semantic_ids_above_the_classes_share_the_last_embedding() -> None:
    """Semantic ids at or above SEMANTIC_CLASSES are clamped into the last class (not an index error)."""
    torch.manual_seed(0)
    embed = SemanticEmbedding(4)
    ids = torch.tensor([[[0, SEMANTIC_CLASSES - 1, SEMANTIC_CLASSES, 200]]])
    out = embed(ids)  # [1, 4, 1, 4]
    w = embed.embed.weight
    expected = torch.stack([w[0], w[-1], w[-1], w[-1]], dim=-1)[:, None]
    torch.testing.assert_close(out[0], expected)


def test_pose_history_ignores_masked_entries() -> None:
    """The positions of missing history entries do not reach the pose-history encoding."""
    torch.manual_seed(0)
    encoder = PoseHistoryEncoder(16, history=4).eval()
    with torch.no_grad():
        torch.testing.assert_close(encoder(_history(1), MASK), encoder(_history(2), MASK))


def test_waypoint_history_ignores_masked_steps() -> None:
    """Missing steps neither carry their positions nor are attended to: their values and their age embeddings
    leave the summary token unchanged."""
    torch.manual_seed(0)
    encoder = WaypointHistoryEncoder(16, history=4, heads=2).eval()
    with torch.no_grad():
        reference = encoder(_history(1), MASK)
        torch.testing.assert_close(encoder(_history(2), MASK), reference)
        encoder.age[:2] += torch.randn(2, 16)  # not a constant shift, which layer norm would remove
        torch.testing.assert_close(encoder(_history(1), MASK), reference)


def test_slot_memory_ignores_masked_frames(batch: dict[str, torch.Tensor]) -> None:
    """The slots read only the frames the mask keeps: the depth codes of missing frames leave them unchanged."""
    torch.manual_seed(0)
    codes = batch[schema.HISTORY_DEPTH][:2].clone()
    memory = SlotMemory(dim=16, history=codes.shape[1], heads=2).eval()
    mask = torch.tensor([[False, False, True, True], [False, True, True, True]])
    other = codes.clone()
    other[0, :2] = 255 - other[0, :2]
    other[1, 0] = 7
    with torch.no_grad():
        torch.testing.assert_close(memory(other, mask), memory(codes, mask))
        assert not torch.allclose(memory(other, torch.ones_like(mask)), memory(codes, torch.ones_like(mask)))


def test_a_view_subset_keeps_each_views_embedding(batch: dict[str, torch.Tensor]) -> None:
    """A batch of the first three views gets the tokens those views get in the five-view batch (view and
    position embeddings indexed from the first view)."""
    torch.manual_seed(0)
    depth, semantic = batch[schema.DEPTH][:2], batch[schema.SEMANTIC][:2]
    views = ViewEncoder(16, channels=4).eval()
    tokens = SemanticTokens(16, channels=4, grid=2, semantic_dim=4, views=5).eval()
    with torch.no_grad():
        torch.testing.assert_close(views(depth[:, :3], semantic[:, :3]), views(depth, semantic)[:, :3])
        torch.testing.assert_close(
            tokens(semantic[:, :3], depth[:, :3]), tokens(semantic, depth)[:, : 3 * 2 * 2]
        )


def test_geometry_tokens_encode_each_patchs_mean_point(batch: dict[str, torch.Tensor]) -> None:
    """The position encoding of each geometry token is fed the mean body-frame point of its patch (view-major,
    then the G x G cells row by row), divided by point_scale."""
    torch.manual_seed(0)
    fe = SpatialFlyFrontEnd(context_dim=16, hidden_dim=16, grid=2, point_scale=20.0).eval()
    depth = batch[schema.DEPTH][:1]  # [1, 5, 16, 16]
    seen: list[torch.Tensor] = []
    hook = fe.geometry.position.register_forward_hook(lambda _m, inputs, _out: seen.append(inputs[0]))
    with torch.no_grad():
        points = lift_depth(depth, fe.rotations)
        fe.geometry(points, depth)
    hook.remove()
    # [1, 5, 16, 16, 3] -> cells of 8 x 8 pixels: [1, 5, 2, 8, 2, 8, 3] -> mean over the pixels of each cell
    expected = points.reshape(1, 5, 2, 8, 2, 8, 3).mean(dim=(3, 5)).reshape(1, 5 * 4, 3) / 20.0
    torch.testing.assert_close(seen[0].reshape(1, 5 * 4, 3), expected, atol=1e-5, rtol=1e-5)


def test_a_closed_gate_ignores_the_geometry() -> None:
    """With the gate at 0 the aligned tokens do not depend on the geometry tokens at all (any geometry, not
    only a shifted copy that layer norm removes); an open gate lets them in."""
    torch.manual_seed(0)
    align = GatedAlignment(16, heads=2, gate_init=0.0).eval()
    sem, geo_a, geo_b = torch.randn(2, 5, 16), torch.randn(2, 7, 16), 3.0 * torch.randn(2, 7, 16)
    with torch.no_grad():
        torch.testing.assert_close(align(sem, geo_a), align(sem, geo_b))
        align.gate.fill_(1.0)
        assert not torch.allclose(align(sem, geo_a), align(sem, geo_b))


def test_goal_candidates_by_hand() -> None:
    """After a 30 degree right turn at the start point, an instruction angle of 60 degrees (its only number)
    gives the step along 60 - 30 = 30 degrees; candidates of absent numbers (and the stated goal, which needs
    two) are invalid, each number's 1 + len(DISTANCES) candidates in one block."""
    odometry = torch.tensor([[0.0, 0.0, 0.0, math.radians(30.0)]])
    numbers = torch.tensor([[60.0, 0.0, 0.0, 0.0]])
    mask = torch.tensor([[True, False, False, False]])
    cand, valid = goal_candidates(odometry, numbers, mask)
    per = 1 + len(DISTANCES)
    assert cand.shape == (1, 2 + 4 * per, 3)
    step = CANDIDATE_STEP * torch.tensor([math.cos(math.radians(30.0)), math.sin(math.radians(30.0)), 0.0])
    torch.testing.assert_close(cand[0, 0], torch.tensor([CANDIDATE_STEP, 0.0, 0.0]))
    # from the start point every distance on the ray has the same bearing, 60 degrees in the start frame
    for i in range(per):
        torch.testing.assert_close(cand[0, 2 + i], step)
    assert valid[0].tolist() == [True, False] + [True] * per + [False] * (3 * per)
