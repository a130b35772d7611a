"""Spline-DiT: pseudo-labels, the fast sampler against the eager one, bf16 inference, caches, CUDA graphs."""

from __future__ import annotations

import copy
import logging
import pickle

import numpy as np
import pytest
import torch
from heads_helpers import CONTEXT_DIM, HORIZON, TINY, expert_waypoints, randomised

from dynfly.heads import SplineDiTHead
from dynfly.motion import bspline
from dynfly.motion.losses import DynamicAwareLoss
from dynfly.native import small_rows
from dynfly.types import Intent

#: fast (hoisted, batched-over-the-grid) sampler vs the eager one, fp32: only summation order differs
FAST_ATOL = 1e-5
#: bf16 weights vs fp32, relative to the output scale (bf16 keeps 8 mantissa bits, ~0.4% per rounding)
BF16_RTOL = 5e-2


def _intent(batch: int = 5, tokens: int | None = 3, seed: int = 1) -> Intent:
    gen = torch.Generator().manual_seed(seed)
    shape = (batch, tokens, CONTEXT_DIM) if tokens else (batch, CONTEXT_DIM)
    return Intent(torch.randn(shape, generator=gen), torch.randn(batch, 3, generator=gen) * 3)


def _noise(batch: int = 5, n_ctrl: int = 8, seed: int = 2) -> torch.Tensor:
    return torch.randn(batch, n_ctrl, 3, generator=torch.Generator().manual_seed(seed))


def test_pseudo_labels_are_the_pinv_fit() -> None:
    head = SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY)
    expert = expert_waypoints(4)
    phi = bspline.basis_matrix(8, 3, HORIZON, dtype=torch.float64).numpy()
    expected = np.einsum("nt,btc->bnc", np.linalg.pinv(phi), expert.double().numpy())
    np.testing.assert_allclose(head.pseudo_labels(expert).numpy(), expected, atol=1e-5)
    torch.testing.assert_close(
        bspline.decode(head.pseudo_labels(expert), head.basis), expert, atol=1e-5, rtol=0
    )


def _training_draws(expert: torch.Tensor) -> tuple[np.ndarray, torch.Tensor, ...]:
    """What a training step of the default head (8 control points, degree 3) draws after ``torch.manual_seed(0)``,
    recomputed: the basis ``Phi [T, N]``, the pseudo-labels ``C* [B, N, 3]``, the noise ``Z``, ``X_tau`` and the
    flow times ``tau [B]``."""
    phi = bspline.basis_matrix(8, 3, HORIZON, dtype=torch.float64).numpy()
    c_star = torch.from_numpy(np.einsum("nt,btc->bnc", np.linalg.pinv(phi), expert.double().numpy())).float()
    torch.manual_seed(0)
    z = torch.randn_like(c_star)
    tau = torch.rand(len(expert))
    return phi, c_star, z, (1 - tau[:, None, None]) * z + tau[:, None, None] * c_star, tau


def test_the_training_loss_is_flow_matching_on_the_pseudo_labels_plus_the_decoded_estimates_terms() -> None:
    """``fm = mean((v - (C* - Z))^2)`` at ``X_tau = (1 - tau) Z + tau C*``, and the dynamic-aware terms of
    ``Phi (Z + v)``, recomputed here from the same draws (noise first, then the flow times)."""
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY)).train()
    intent, expert = _intent(batch=4), expert_waypoints(4)
    torch.manual_seed(0)
    terms = head.loss(intent, expert)
    phi, c_star, z, x_tau, tau = _training_draws(expert)
    v = head.net(x_tau, tau, intent.context.mean(dim=1), intent.target)
    torch.testing.assert_close(terms["fm"], ((v - (c_star - z)) ** 2).mean(), atol=1e-5, rtol=1e-4)
    estimate = torch.einsum("tn,bnc->btc", torch.from_numpy(phi).float(), z + v)
    for name, value in head.dyn_loss.terms(estimate, expert, intent.target).items():
        torch.testing.assert_close(terms[name], value, atol=1e-5, rtol=1e-4)
    assert terms["fm"] > 0 and terms["pos"] > 0


def test_the_dynamic_terms_of_the_decoded_estimate_train_the_network() -> None:
    """With ``fm = 0`` the loss is the dynamic-aware terms of ``Phi (Z + v)``: its gradient reaches the network's
    weights and equals the gradient of the same terms recomputed from the same draws."""
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, dyn_loss=DynamicAwareLoss(fm=0.0), **TINY)).train()
    intent, expert = _intent(batch=4, tokens=None), expert_waypoints(4)
    weight = head.net.out.weight
    torch.manual_seed(0)
    loss = head.loss(intent, expert)["loss"]
    (grad,) = torch.autograd.grad(loss, weight)

    phi, _, z, x_tau, tau = _training_draws(expert)
    v = head.net(x_tau, tau, intent.context, intent.target)
    estimate = torch.einsum("tn,bnc->btc", torch.from_numpy(phi).float(), z + v)
    reference = head.dyn_loss.compute(estimate, expert, intent.target)["loss"]
    (expected,) = torch.autograd.grad(reference, weight)
    assert expected.abs().max() > 1e-4
    torch.testing.assert_close(grad, expected, atol=1e-5, rtol=1e-4)


def test_untrained_head_predicts_zero_velocity() -> None:
    """Zero-initialised output: every step keeps the noise, so the trajectory is the decoded noise."""
    head = SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY).eval()
    noise = _noise()
    out = head.generate(_intent(), noise=noise)
    torch.testing.assert_close(out, bspline.decode(noise, head.basis))


@pytest.mark.parametrize("conditioning", ["add", "adaln"])
@pytest.mark.parametrize("solver", ["euler", "midpoint", "heun"])
def test_fast_path_equals_eager_path(conditioning: str, solver: str) -> None:
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, solver=solver, conditioning=conditioning, **TINY))
    intent, noise = _intent(), _noise()
    eager = head.generate_eager(intent, noise=noise)
    fast = head.generate(intent, noise=noise)
    assert eager.abs().max() > 0.5  # a non-trivial trajectory
    torch.testing.assert_close(fast, eager, atol=FAST_ATOL, rtol=0)
    torch.testing.assert_close(
        head.generate(intent, noise=noise, steps=3),
        head.generate_eager(intent, noise=noise, steps=3),
        atol=FAST_ATOL,
        rtol=0,
    )


def test_velocity_method_is_one_network_forward() -> None:
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, conditioning="adaln", **TINY))
    intent, x = _intent(), _noise()
    tau = torch.tensor([0.0, 0.1, 0.5, 0.9, 1.0])
    context = intent.context.mean(dim=1)
    with torch.no_grad():
        expected = head.net(x, tau, context, intent.target)
        got = head.velocity(x, tau, head.static_condition(intent))
    torch.testing.assert_close(got, expected)


@pytest.mark.parametrize("conditioning", ["add", "adaln"])
def test_bf16_inference_is_close_to_fp32(conditioning: str) -> None:
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, conditioning=conditioning, **TINY))
    intent, noise = _intent(), _noise()
    fp32 = head.generate(intent, noise=noise)
    head.inference_dtype = "bfloat16"
    bf16 = head.generate(intent, noise=noise)
    assert bf16.dtype == torch.float32
    assert head.inference_net().dtype == torch.bfloat16 and head.net.dtype == torch.float32
    scale = fp32.abs().max().item()
    assert 0 < (bf16 - fp32).abs().max().item() < BF16_RTOL * scale
    # the bf16 copy is not part of the module: not in the state dict, not among the parameters
    assert all(p.dtype == torch.float32 for p in head.parameters())
    assert set(head.state_dict()) == {k for k, _ in head.named_parameters()}
    with torch.inference_mode():  # the way Lightning runs validation / prediction
        torch.testing.assert_close(head.generate(intent, noise=noise), bf16)


def test_packed_bf16_network_keeps_its_token_input_and_output_layers_in_float32() -> None:
    """CPU inference copies in bf16 compute the 3-wide ``w_in`` / ``out`` and the final norm in float32 (PyTorch's
    bf16 CPU kernels are several times slower at those sizes); the condition and the blocks stay bf16."""
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY))
    head.inference_dtype = "bfloat16"
    net = head.inference_net()
    if net.blocks[0]._packed is None:
        pytest.skip("no oneDNN: the inference copy is not packed")
    assert net.dtype == torch.bfloat16 and net.blocks[0].qkv.weight.dtype == torch.bfloat16
    assert {layer.weight.dtype for layer in (net.w_in, net.final_norm, net.out)} == {torch.float32}
    x, tau, intent = _noise(), torch.rand(5), _intent(tokens=None)
    context, target = intent.context, intent.target
    cond = net.condition(net.static_condition(context, target), net.time_embedding(tau))
    velocity = net.denoise(x, cond)
    assert velocity.dtype == torch.float32
    exact = head.net.double()(x.double(), tau.double(), context.double(), target.double())
    all_bf16 = copy.deepcopy(head.net).bfloat16().eval()(x, tau, context, target).double()
    assert (velocity.double() - exact).abs().max() <= (all_bf16 - exact).abs().max()


@pytest.mark.skipif(not small_rows.bf16_available(), reason=f"native bf16 kernels: {small_rows.status()}")
def test_bf16_few_rows_run_the_native_amx_blocks_and_stay_close_to_fp32(monkeypatch) -> None:
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY))
    intent, noise = _intent(batch=2), _noise(batch=2)
    fp32 = head.generate_eager(intent, noise=noise)
    head.inference_dtype = "bfloat16"
    calls = []
    fused = small_rows.encoder_stack
    monkeypatch.setattr(
        small_rows, "encoder_stack", lambda *a: calls.append((a[0].dtype, a[2].dtype)) or fused(*a)
    )
    bf16 = head.generate(intent, noise=noise)
    # all the blocks in one call per step: bf16 weights, the float32 token rows going in and out unrounded
    assert calls == [(torch.float32, torch.bfloat16)] * head.steps
    scale = fp32.abs().max().item()
    assert 0 < (bf16 - fp32).abs().max().item() < BF16_RTOL * scale


@pytest.mark.skipif(not small_rows.available(), reason=f"native kernels {small_rows.status()}")
@pytest.mark.parametrize("batch", [1, 4])
def test_few_rows_run_the_native_blocks_and_equal_the_eager_sampler(batch: int, monkeypatch) -> None:
    """Where it is the faster path (``small_rows.use_for``) the encoder blocks are one native call per step; the
    trajectories equal the eager sampler's, and the oneDNN path's, within the fast path's tolerance."""
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY))
    intent, noise = _intent(batch=batch), _noise(batch=batch)
    calls = []
    fused = small_rows.encoder_stack
    monkeypatch.setattr(small_rows, "encoder_stack", lambda *a: calls.append(a[0].shape) or fused(*a))
    fast = head.generate(intent, noise=noise)
    assert calls == [(batch * 8, TINY["hidden_dim"])] * head.steps
    eager = head.generate_eager(intent, noise=noise)
    assert eager.abs().max() > 0.5
    torch.testing.assert_close(fast, eager, atol=FAST_ATOL, rtol=0)
    calls.clear()
    with small_rows.disabled():
        torch.testing.assert_close(head.generate(intent, noise=noise), fast, atol=FAST_ATOL, rtol=0)
    assert not calls


def test_caches_follow_weight_updates(tiny_batch) -> None:
    """After an optimiser step the cached time embeddings and the bf16 copy are rebuilt."""
    intent, expert = tiny_batch
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY)).train()
    noise = _noise(batch=8)
    head.generate(intent, noise=noise)
    head.inference_dtype = "bfloat16"
    head.generate(intent, noise=noise)
    before_copy = head.inference_net()
    opt = torch.optim.Adam(head.parameters(), lr=1e-2)
    head.loss(intent, expert)["loss"].backward()
    opt.step()
    head.eval()
    assert head.inference_net() is not before_copy
    head.inference_dtype = "float32"
    torch.testing.assert_close(
        head.generate(intent, noise=noise), head.generate_eager(intent, noise=noise), atol=FAST_ATOL, rtol=0
    )
    # loading weights in place also refreshes the caches
    other = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY), seed=5)
    head.load_state_dict(other.state_dict())
    torch.testing.assert_close(
        head.generate(intent, noise=noise), other.generate(intent, noise=noise), atol=FAST_ATOL, rtol=0
    )


def test_token_context_is_pooled() -> None:
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY))
    tokens = _intent(tokens=4)
    pooled = Intent(tokens.context.mean(dim=1), tokens.target)
    noise = _noise()
    torch.testing.assert_close(head.generate(tokens, noise=noise), head.generate(pooled, noise=noise))


def test_generation_is_deterministic_given_noise_and_random_without() -> None:
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY))
    intent, noise = _intent(), _noise()
    torch.testing.assert_close(head.generate(intent, noise=noise), head.generate(intent, noise=noise))
    assert not torch.allclose(head.generate(intent), head.generate(intent))


def test_generation_in_train_mode_samples_with_dropout_off_on_every_path(monkeypatch) -> None:
    """The packed CPU copy is always in eval mode; the head's own network (CUDA fp32, torch.compile, no oneDNN, and
    the reference sampler) sampled in the module's mode, so with dropout a train-mode call differed call to call."""
    import dynfly.heads.spline_dit as spline_dit_module

    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, **{**TINY, "dropout": 0.5}))
    intent, noise = _intent(), _noise()
    expected = head.generate_eager(intent, noise=noise)  # eval mode
    head.train()
    monkeypatch.setattr(
        spline_dit_module, "onednn_linear_available", lambda: False
    )  # sample on head.net itself
    assert head.inference_net() is head.net
    for sampler in (head.generate, head.generate_eager):
        torch.testing.assert_close(sampler(intent, noise=noise), expected, atol=FAST_ATOL, rtol=0)
    assert head.training and head.net.training  # its own mode after


@pytest.mark.parametrize("n_ctrl", [2, 4, 8, 12])
def test_control_point_counts_construct_and_generate(n_ctrl: int, tiny_batch) -> None:
    intent, expert = tiny_batch
    head = SplineDiTHead(CONTEXT_DIM, HORIZON, n_ctrl=n_ctrl, **TINY)
    assert head.degree == min(3, n_ctrl - 1)
    assert head.generate(intent).shape == (8, HORIZON, 3)
    assert torch.isfinite(head.loss(intent, expert)["loss"])


def test_bad_settings_are_clear_errors() -> None:
    with pytest.raises(ValueError, match=r"head\.degree=8 with head\.n_ctrl=8"):
        SplineDiTHead(CONTEXT_DIM, HORIZON, n_ctrl=8, degree=8, **TINY)
    with pytest.raises(ValueError, match=r"head\.solver='rk45'.*euler, midpoint, heun"):
        SplineDiTHead(CONTEXT_DIM, HORIZON, solver="rk45", **TINY)
    with pytest.raises(ValueError, match=r"head\.conditioning='cross'.*add, adaln"):
        SplineDiTHead(CONTEXT_DIM, HORIZON, conditioning="cross", **TINY)
    with pytest.raises(ValueError, match=r"head\.inference_dtype='float16'.*float32, bfloat16"):
        SplineDiTHead(CONTEXT_DIM, HORIZON, inference_dtype="float16", **TINY)
    with pytest.raises(ValueError, match=r"head\.hidden_dim=30 must be divisible by head\.heads=4"):
        SplineDiTHead(CONTEXT_DIM, HORIZON, hidden_dim=30, depth=1, heads=4)
    with pytest.raises(ValueError, match=r"head\.fit_method='qr'"):
        SplineDiTHead(CONTEXT_DIM, HORIZON, fit_method="qr", **TINY)
    head = SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY)
    with pytest.raises(ValueError, match=r"noise must be \[B, n_ctrl, 3\] = \(5, 8, 3\), got \(5, 7, 3\)"):
        head.generate(_intent(), noise=torch.zeros(5, 7, 3))
    with pytest.raises(ValueError, match=r"expected \[B, 16\] or \[B, M, 16\].*front_end\.context_dim"):
        head.generate(Intent(torch.zeros(5, 12), torch.zeros(5, 3)))
    with pytest.raises(ValueError, match=r"expert waypoints must be \[B, 7, 3\]"):
        head.loss(_intent(), torch.zeros(5, 6, 3))
    with pytest.raises(ValueError, match=r"head\.steps=0"):
        head.generate(_intent(), steps=0)


needs_cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")


@needs_cuda
@pytest.mark.parametrize("inference_dtype", ["float32", "bfloat16"])
@pytest.mark.parametrize("conditioning", ["add", "adaln"])
def test_cuda_graph_equals_the_fast_path(inference_dtype: str, conditioning: str) -> None:
    head = randomised(
        SplineDiTHead(
            CONTEXT_DIM,
            HORIZON,
            conditioning=conditioning,
            solver="heun",
            inference_dtype=inference_dtype,
            **TINY,
        )
    ).cuda()
    intent = _intent()
    intent = Intent(intent.context.cuda(), intent.target.cuda())
    noise = _noise().cuda()
    plain = head.generate(intent, noise=noise)
    head.cuda_graph = True
    graphed = head.generate(intent, noise=noise)
    torch.testing.assert_close(graphed, plain, atol=1e-5, rtol=0)
    # a replay with new inputs of the same shape uses them
    noise2 = _noise(seed=9).cuda()
    head.cuda_graph = False
    plain2 = head.generate(intent, noise=noise2)
    head.cuda_graph = True
    torch.testing.assert_close(head.generate(intent, noise=noise2), plain2, atol=1e-5, rtol=0)
    assert len(head._graphs) == 1


@pytest.mark.parametrize("conditioning", ["add", "adaln"])
@pytest.mark.parametrize("solver", ["euler", "heun"])
def test_the_captured_sampler_exports_so_it_reads_nothing_on_the_host(conditioning: str, solver: str) -> None:
    """What a CUDA graph capture of the sampler needs, checked without a GPU: ``torch.export`` traces the function
    the graph captures (:meth:`SplineDiTHead.sample_control_points`) on symbolic shapes, so a host read
    (``.item()``), a branch on a tensor's value or a shape-dependent branch on the batch would fail it; the
    exported program, traced at batch 5, matches eager at batch 2."""

    class Sampler(torch.nn.Module):
        def __init__(self, head: SplineDiTHead) -> None:
            super().__init__()
            self.head = head

        def forward(self, context: torch.Tensor, target: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
            return self.head.sample_control_points(context, target, noise, 3)

    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, conditioning=conditioning, solver=solver, **TINY))
    intent, noise = _intent(tokens=None), _noise()
    batch = torch.export.Dim("batch")
    with torch.no_grad():
        exported = torch.export.export(
            Sampler(head), (intent.context, intent.target, noise), dynamic_shapes=({0: batch},) * 3
        )
        reads = [
            n for n in exported.graph.nodes if str(n.target).startswith(("aten.item", "aten._local_scalar"))
        ]
        assert reads == []  # a host read that export could carry symbolically is still a sync on CUDA
        program = exported.module()
        small, small_noise = _intent(batch=2, tokens=None, seed=4), _noise(batch=2, seed=5)
        expected = head.sample_control_points(small.context, small.target, small_noise, 3)
    torch.testing.assert_close(program(small.context, small.target, small_noise), expected, atol=1e-5, rtol=0)


@needs_cuda
def test_fast_sampler_makes_no_host_synchronisation() -> None:
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, conditioning="adaln", **TINY)).cuda()
    intent = _intent()
    intent = Intent(intent.context.cuda(), intent.target.cuda())
    noise = _noise().cuda()
    head.generate(intent, noise=noise)  # fill the caches
    torch.cuda.synchronize()
    torch.cuda.set_sync_debug_mode("error")
    try:
        head.generate(intent, noise=noise)
    finally:
        torch.cuda.set_sync_debug_mode("default")


def test_copies_leave_the_inference_caches_behind() -> None:
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, inference_dtype="bfloat16", **TINY))
    intent, noise = _intent(), _noise()
    out = head.generate(intent, noise=noise)
    assert head._cast_net is not None and head._time_cache
    for clone in (copy.deepcopy(head), pickle.loads(pickle.dumps(head))):
        assert clone._cast_net is None and clone._time_cache == {}
        torch.testing.assert_close(clone.generate(intent, noise=noise), out)


@pytest.mark.slow
@pytest.mark.parametrize("conditioning", ["add", "adaln"])
def test_torch_compile_equals_the_eager_sampler(conditioning: str) -> None:
    """``torch_compile=True``: the compiled loop matches the eager reference in fp32, stays within bf16's rounding
    of it with bf16 weights, and follows weights loaded in place."""
    head = randomised(
        SplineDiTHead(CONTEXT_DIM, HORIZON, conditioning=conditioning, torch_compile=True, **TINY)
    )
    intent, noise = _intent(), _noise()
    eager = head.generate_eager(intent, noise=noise)
    torch.testing.assert_close(head.generate(intent, noise=noise), eager, atol=FAST_ATOL, rtol=0)
    assert head._compiled_integrate is not None
    other = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, conditioning=conditioning, **TINY), seed=5)
    head.load_state_dict(other.state_dict())
    torch.testing.assert_close(
        head.generate(intent, noise=noise), other.generate_eager(intent, noise=noise), atol=FAST_ATOL, rtol=0
    )
    head.inference_dtype = "bfloat16"
    bf16 = head.generate(intent, noise=noise)
    fp32 = other.generate_eager(intent, noise=noise)
    assert 0 < (bf16 - fp32).abs().max().item() < BF16_RTOL * fp32.abs().max().item()


def test_torch_compile_on_the_cpu_says_once_that_eager_is_faster_there(caplog) -> None:
    """Building the compiled loop (compilation itself waits for the first call) warns on CPU weights, once."""
    head = SplineDiTHead(CONTEXT_DIM, HORIZON, torch_compile=True, **TINY)
    with caplog.at_level(logging.WARNING, logger="dynfly.heads.spline_dit"):
        first = head._integrator()
        assert head._integrator() is first
    warnings = [r.getMessage() for r in caplog.records if r.name == "dynfly.heads.spline_dit"]
    assert len(warnings) == 1 and "torch_compile=true on the CPU" in warnings[0]


@pytest.mark.parametrize("inference_dtype", ["float32", "bfloat16"])
def test_a_generate_under_autocast_leaves_the_plain_one_unchanged(inference_dtype: str) -> None:
    """The time embeddings cached by a call inside a bf16 autocast region are those of a plain call: the next
    plain generate equals a fresh head's bit for bit."""
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, inference_dtype=inference_dtype, **TINY))
    fresh = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, inference_dtype=inference_dtype, **TINY))
    intent, noise = _intent(), _noise()
    with torch.autocast("cpu", dtype=torch.bfloat16):
        head.generate(intent, noise=noise)
    assert all(emb.dtype == head.inference_net().dtype for _w, _t, emb in head._time_cache.values())
    assert torch.equal(head.generate(intent, noise=noise), fresh.generate(intent, noise=noise))


@pytest.mark.parametrize("inference_dtype", ["float32", "bfloat16"])
def test_generate_returns_float32_waypoints_under_autocast(inference_dtype: str) -> None:
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, inference_dtype=inference_dtype, **TINY))
    with torch.autocast("cpu", dtype=torch.bfloat16):
        out = head.generate(_intent(), steps=2, noise=_noise())
        eager = head.generate_eager(_intent(), steps=2, noise=_noise())
    assert out.dtype == torch.float32 and eager.dtype == torch.float32


def test_pseudo_labels_and_the_training_decode_are_float32_under_autocast() -> None:
    """bf16-mixed training: the pseudo-label fit and the decode of ``Z + v`` stay float32 (and equal the plain fit)."""
    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, **TINY)).train()
    expert = expert_waypoints(4) * 10
    plain = head.pseudo_labels(expert)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        labels = head.pseudo_labels(expert)
        torch.manual_seed(0)
        terms = head.loss(Intent(_intent(batch=4).context, expert[:, 4].clone()), expert)
    assert labels.dtype == torch.float32 and torch.equal(labels, plain)
    assert all(v.dtype == torch.float32 for v in terms.values())
    terms["loss"].backward()


def test_torch_compile_follows_a_shrinking_batch_without_recompiling_every_size() -> None:
    """The closed loop samples a batch that shrinks as episodes end: after the first (static) compile one graph
    with a dynamic batch serves the other sizes (batch 1, which Dynamo specialises, gets its own), far below
    Dynamo's recompile limit; ``dynamic=False`` compiled one graph per size. The cheap ``eager`` backend stands in
    for inductor: graph capture and guards are Dynamo's in both."""
    from torch._dynamo.utils import counters

    head = randomised(SplineDiTHead(CONTEXT_DIM, HORIZON, torch_compile=True, **TINY))
    head.compile_backend = "eager"

    def check(batch: int) -> None:
        intent, noise = _intent(batch=batch, seed=batch), _noise(batch=batch, seed=batch)
        out = head.generate(intent, steps=2, noise=noise)
        eager = head.generate_eager(intent, steps=2, noise=noise)
        torch.testing.assert_close(out, eager, atol=FAST_ATOL, rtol=0)

    torch._dynamo.reset()
    counters.clear()
    try:
        check(6)
        check(6)
        assert counters["stats"]["unique_graphs"] == 1  # a fixed batch compiles once, for its exact shapes
        for batch in (5, 4, 3, 2, 1, 6, 3, 1):
            check(batch)
        assert counters["stats"]["unique_graphs"] <= 3
    finally:
        torch._dynamo.reset()
        counters.clear()
