"""The paper's Spline-DiT head: conditional flow matching in B-spline control-point space.

Training (per sample): pseudo-labels ``C* = Phi^+ Y*`` ``[B, N, 3]`` (a precomputed fitting matrix: the
pseudo-inverse for ``fit_method="pinv"``, its regularised forms for ``ridge`` / ``smooth``), noise
``Z ~ N(0, I)``, ``tau ~ U(0, 1)``, ``X_tau = (1 - tau) Z + tau C*``; ``L_FM = MSE(v, C* - Z)`` (mean over
elements); the auxiliary estimate ``C_hat = Z + v`` is decoded by ``Phi`` into ``Y_hat`` ``[B, T, 3]`` for the
dynamic-aware terms (the target term uses ``intent.target``).

Inference: ``steps`` of ``solver`` from ``C^(0) ~ N(0, I)`` (or the passed ``noise`` ``[B, N, 3]``), decoded by
``Phi``. The default path hoists everything that does not depend on the state: the context / target condition once
per call, the time embeddings of the fixed grid cached per (steps, solver, device, dtype) and the per-step
conditioning batched over the grid; nothing reads a tensor on the host inside the loop. Options:
``inference_dtype="bfloat16"`` runs a bf16 copy of the weights (refreshed when the weights change; the state is
integrated in float32); on the CPU the inference copy's encoder weights are pre-packed for oneDNN (GELU and
residual adds fused into the products); ``cuda_graph=True`` replays the whole sampler as one CUDA graph on CUDA inputs;
``torch_compile=True`` runs the integration loop under ``torch.compile`` with automatic dynamic shapes (the first
batch size compiles static shapes, a second one a graph with a dynamic batch, batch 1 its own: a shrinking closed-loop
batch stays within Dynamo's recompile limit; the weights are then left unpacked, inductor lays them out itself).
The graphed sampler runs with autocast disabled (``inference_dtype`` alone sets its precision), and ``generate``
returns float32 waypoints inside an autocast region too.
:meth:`generate_eager` is the plain reference path the fast one is tested against.
"""

from __future__ import annotations

import copy
import logging
from collections import OrderedDict
from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from dynfly.checks import flag
from dynfly.errors import ConfigError
from dynfly.heads.base import TrajectoryHead, check_expert, head_inputs
from dynfly.heads.graphed_sampler import GraphedSampler
from dynfly.heads.inference import INFERENCE_DTYPES
from dynfly.heads.layers import onednn_linear_available
from dynfly.heads.spline_dit_net import SplineDiT
from dynfly.module_modes import evaluating
from dynfly.motion import bspline, flow
from dynfly.motion.losses import DynamicAwareLoss
from dynfly.motion.precision import autocast_off
from dynfly.types import Intent

log = logging.getLogger(__name__)

#: captured CUDA graphs kept per head (oldest dropped first).
MAX_GRAPHS = 8


class SplineDiTHead(TrajectoryHead):
    """Spline-DiT: ``(context [B, D] or [B, M, D], target [B, 3])`` -> waypoints ``[B, T, 3]`` (body frame, m).

    Sizes default to the paper's (hidden 512, 6 blocks, 8 heads, MLP ratio 4, 8 cubic control points, 10 Euler
    steps). ``fit_method`` / ``fit_weight``: how pseudo-labels are fitted (see :func:`dynfly.motion.fitting_matrix`).
    """

    #: the ``torch.compile`` backend of ``torch_compile=True`` (torch's default; tests set the cheap ``"eager"``)
    compile_backend: str = "inductor"

    def __init__(
        self,
        context_dim: int,
        horizon: int,
        dyn_loss: DynamicAwareLoss | None = None,
        n_ctrl: int = 8,
        degree: int | str | None = "auto",
        hidden_dim: int = 512,
        depth: int = 6,
        heads: int = 8,
        mlp_ratio: float = 4.0,
        dropout: float = 0.0,
        steps: int = 10,
        solver: str = "euler",
        conditioning: str = "add",
        fit_method: str = "pinv",
        fit_weight: float = 1e-3,
        inference_dtype: str = "float32",
        cuda_graph: bool = False,
        time_scale: float = 1000.0,
        torch_compile: bool = False,
    ) -> None:
        super().__init__()
        flow.check_solver(solver, steps)
        if inference_dtype not in INFERENCE_DTYPES:
            raise ConfigError(
                f"head.inference_dtype={inference_dtype!r}: unknown; known: {', '.join(INFERENCE_DTYPES)}"
            )
        self.horizon, self.context_dim, self.n_ctrl = horizon, context_dim, n_ctrl
        self.degree = bspline.resolve_degree(degree, n_ctrl)
        self.steps, self.solver = steps, solver
        self.inference_dtype = inference_dtype
        self.cuda_graph = flag("head.cuda_graph (inference.cuda_graph)", cuda_graph)
        self.torch_compile = flag("head.torch_compile (inference.torch_compile)", torch_compile)
        self.dyn_loss = dyn_loss if dyn_loss is not None else DynamicAwareLoss()
        basis = bspline.basis_matrix(n_ctrl, self.degree, horizon)
        self.register_buffer("basis", basis, persistent=False)
        self.register_buffer("fit", bspline.fitting_matrix(basis, fit_method, fit_weight), persistent=False)
        self.net = SplineDiT(
            context_dim,
            n_ctrl,
            hidden_dim,
            depth,
            heads,
            mlp_ratio,
            dropout,
            conditioning,
            time_scale=time_scale,
        )
        # Inference caches: kept out of the module's children, buffers and state_dict.
        self._cast_net: tuple[tuple, SplineDiT] | None = None
        self._time_cache: dict[tuple, tuple[tuple, Tensor, Tensor]] = {}
        self._graphs: OrderedDict[tuple, GraphedSampler] = OrderedDict()
        self._compiled_integrate: Callable[..., Tensor] | None = None

    # ---- training ------------------------------------------------------------------------------------------
    def pseudo_labels(self, expert: Tensor) -> Tensor:
        """``C* = F Y*``: control points ``[B, N, 3]`` of expert waypoints ``[B, T, 3]``, ``F`` the fitting matrix of
        ``fit_method`` (``Phi^+`` for pinv)."""
        check_expert(expert, self.horizon)
        return bspline.apply_fit(expert, self.fit.to(expert.dtype))

    def loss(self, intent: Intent, expert: Tensor) -> dict[str, Tensor]:
        """Flow-matching term ``fm`` plus the dynamic-aware terms of ``Phi (Z + v)``; ``"loss"`` the weighted sum."""
        context, target = head_inputs(intent, self.context_dim)
        c_star = self.pseudo_labels(expert)
        z = torch.randn_like(c_star)
        tau = torch.rand(c_star.shape[0], device=c_star.device)
        v = self.net(flow.interpolate(z, c_star, tau), tau, context, target).to(c_star.dtype)
        # mean over control points and axes (and batch) = the paper's ||v - u||^2 / 3N: loss.fm = w weighs like
        # the paper's lambda_FM = w / 3N (3N = 24 at N = 8)
        fm = F.mse_loss(v, flow.target_field(z, c_star))
        pred = bspline.decode(z + v, self.basis)
        return self.dyn_loss.compute(pred, expert, target, extra={"fm": fm})

    # ---- inference -----------------------------------------------------------------------------------------
    @torch.no_grad()
    def generate(self, intent: Intent, *, steps: int | None = None, noise: Tensor | None = None) -> Tensor:
        """Waypoints ``[B, T, 3]`` (float32, inside autocast regions too): ``steps`` (default ``self.steps``) of
        ``self.solver`` from ``noise`` ``[B, N, 3]``."""
        steps = self.steps if steps is None else steps
        flow.check_solver(self.solver, steps)
        context, target = head_inputs(intent, self.context_dim)
        noise = self._initial_noise(context, noise)
        with evaluating(self.net):
            if self.cuda_graph and noise.is_cuda:
                ctrl = self._graphed(context, target, noise, steps)(context, target, noise)
            else:
                ctrl = self.sample_control_points(context, target, noise, steps)
        return bspline.decode(ctrl, self.basis)

    @torch.no_grad()
    def generate_eager(
        self, intent: Intent, *, steps: int | None = None, noise: Tensor | None = None
    ) -> Tensor:
        """The reference sampler: the full fp32 network (condition included) at every velocity evaluation."""
        steps = self.steps if steps is None else steps
        context, target = head_inputs(intent, self.context_dim)
        noise = self._initial_noise(context, noise)
        with evaluating(self.net):
            ctrl = flow.sample(lambda x, tau: self.net(x, tau, context, target), noise, steps, self.solver)
        return bspline.decode(ctrl, self.basis)

    def sample_control_points(self, context: Tensor, target: Tensor, noise: Tensor, steps: int) -> Tensor:
        """The fast sampler: control points ``[B, N, 3]`` (float32) from pooled ``context`` ``[B, D]``, ``target``
        ``[B, 3]`` (body frame, metres) and initial ``noise`` ``[B, N, 3]``, after ``steps`` of the solver."""
        net = self.inference_net()
        taus, time_emb = self._time_embeddings(net, steps, noise.device)
        return self._integrator()(net, context, target, noise, steps, taus, time_emb)

    def static_condition(self, intent: Intent) -> Tensor:
        """The time-independent condition ``Proj_vis(f) + MLP_tar(g)`` ``[B, d]`` of the inference network."""
        context, target = head_inputs(intent, self.context_dim)
        return self.inference_net().static_condition(context, target)

    def velocity(self, x: Tensor, tau: Tensor, cond_static: Tensor) -> Tensor:
        """One forward of the inference network: ``x`` ``[B, N, 3]``, ``tau`` ``[B]``, ``cond_static`` ``[B, d]``."""
        net = self.inference_net()
        return net.denoise(x, net.condition(cond_static, net.time_embedding(tau)))

    def inference_net(self) -> SplineDiT:
        """The network the fast sampler runs: an eval-mode copy in ``inference_dtype`` (rebuilt when the weights
        change), with pre-packed oneDNN linear layers on the CPU; ``self.net`` itself where neither applies
        (float32 on CUDA, or while tracing / compiling, which need plain ATen ops)."""
        dtype = INFERENCE_DTYPES[self.inference_dtype]
        pack = self._packs_for_cpu()
        if dtype == self.net.dtype and not pack:
            return self.net
        key = (dtype, pack, _weights_key(self.net))
        if self._cast_net is None or self._cast_net[0] != key:
            # built outside inference mode so the copy holds ordinary tensors whichever mode generate() runs in
            with torch.inference_mode(False), torch.no_grad():
                cast = copy.deepcopy(self.net).to(dtype).eval().requires_grad_(False)
                if pack:
                    cast.pack()
            self._cast_net = (key, cast)
        return self._cast_net[1]

    def _packs_for_cpu(self) -> bool:
        """Whether the inference copy pre-packs its weights: CPU weights, oneDNN present, plain eager execution."""
        return (
            not self.torch_compile
            and self.net.out.weight.device.type == "cpu"
            and onednn_linear_available()
            and not _building_a_program()
        )

    # ---- internals -----------------------------------------------------------------------------------------
    def _integrator(self) -> Callable[..., Tensor]:
        """:meth:`_integrate`, under ``torch.compile`` (built once) when ``torch_compile`` is set.

        ``dynamic=None`` (automatic dynamic shapes): the first call compiles for its exact shapes (as a fixed batch
        always did); a call with a new batch size recompiles once with a symbolic batch that later sizes reuse
        (Dynamo specialises batch 1, one more graph), where ``dynamic=False`` compiled every size of a shrinking
        closed-loop batch and hit the recompile limit after 8."""
        if not self.torch_compile:
            return self._integrate
        if self._compiled_integrate is None:
            if self.net.out.weight.device.type == "cpu":
                log.warning(
                    "inference.torch_compile=true on the CPU: the compiled sampler runs without the pre-packed weights "
                    "and native encoder blocks, and measured 2-3x slower than the eager one at batch 1 "
                    "(python -m dynfly.bench --only sampling --compile); leave it off there"
                )
            self._compiled_integrate = torch.compile(
                self._integrate, dynamic=None, backend=self.compile_backend
            )
        return self._compiled_integrate

    def _integrate(
        self,
        net: SplineDiT,
        context: Tensor,
        target: Tensor,
        noise: Tensor,
        steps: int,
        taus: Tensor,
        time_emb: Tensor,
    ) -> Tensor:
        """Integrate with the condition hoisted: ``cond`` ``[K, B, C]`` for the K grid times, computed once."""
        static = net.static_condition(context, target)
        cond = net.condition(static.unsqueeze(0), time_emb.unsqueeze(1))

        def velocity(x: Tensor, k: int, _tau: Tensor) -> Tensor:
            return net.denoise(x, cond[k])

        return flow.sample_on_grid(velocity, noise, steps, self.solver, taus=taus)

    def _time_embeddings(self, net: SplineDiT, steps: int, device: torch.device) -> tuple[Tensor, Tensor]:
        """The grid ``taus`` ``[K]`` and ``MLP_tau(Embed(taus))`` ``[K, d]``, cached per (steps, solver, device, dtype).

        Computed with autocast disabled, in the network's dtype: a cached embedding never depends on whether the
        call that filled the cache ran inside an autocast region (the key does not say so)."""
        if torch.compiler.is_exporting():  # traced on fake tensors: nothing to cache, computed in the program
            taus = flow.time_grid(steps, self.solver, device=device)
            return taus, net.time_embedding(taus)
        key = (steps, self.solver, device, net.dtype)
        weights = _weights_key(self.net.mlp_tau)  # the cast copy follows these weights
        hit = self._time_cache.get(key)
        if hit is None or hit[0] != weights:
            taus = flow.time_grid(steps, self.solver, device=device)
            with autocast_off(device):
                hit = (weights, taus, net.time_embedding(taus))
            self._time_cache[key] = hit
        return hit[1], hit[2]

    def _graphed(self, context: Tensor, target: Tensor, noise: Tensor, steps: int) -> GraphedSampler:
        """The captured sampler for these shapes / dtypes / steps and the current inference weights (captured and
        replayed with autocast disabled, see :class:`GraphedSampler`: the same graph serves calls in and out of
        autocast regions)."""
        net = self.inference_net()
        key = (
            tuple(context.shape),
            context.dtype,
            target.dtype,
            tuple(noise.shape),
            steps,
            self.solver,
            context.device,
            id(net),
            tuple(p.data_ptr() for p in net.parameters()),
        )
        runner = self._graphs.get(key)
        if runner is None:
            # graphs of older weights (a rebuilt bf16 copy, moved parameters) are never replayed again
            self._graphs = OrderedDict((k, g) for k, g in self._graphs.items() if k[-2:] == key[-2:])
            taus = flow.time_grid(steps, self.solver, device=context.device)

            def run(ctx: Tensor, tgt: Tensor, z: Tensor) -> Tensor:
                return self._integrator()(net, ctx, tgt, z, steps, taus, net.time_embedding(taus))

            runner = GraphedSampler(run, (context, target, noise))
            self._graphs[key] = runner
            while len(self._graphs) > MAX_GRAPHS:
                self._graphs.popitem(last=False)
        return runner

    def _initial_noise(self, context: Tensor, noise: Tensor | None) -> Tensor:
        shape = (context.shape[0], self.n_ctrl, 3)
        if noise is None:
            return torch.randn(shape, device=context.device)
        if tuple(noise.shape) != shape:
            raise ValueError(
                f"SplineDiTHead.generate: noise must be [B, n_ctrl, 3] = {shape}, got {tuple(noise.shape)}"
            )
        return noise.to(device=context.device, dtype=torch.float32)

    def _clear_caches(self) -> None:
        self._cast_net, self._time_cache, self._graphs = None, {}, OrderedDict()
        self._compiled_integrate = None

    def _apply(self, fn, recurse: bool = True) -> nn.Module:
        """Moving or casting the module invalidates the inference caches (they hold device tensors)."""
        self._clear_caches()
        return super()._apply(fn, recurse)

    def __getstate__(self) -> dict:
        """Copies and pickles leave the caches behind (CUDA graphs cannot be copied; the rest is rebuilt)."""
        state = self.__dict__.copy()
        state.update(_cast_net=None, _time_cache={}, _graphs=OrderedDict(), _compiled_integrate=None)
        return state


def _building_a_program() -> bool:
    """True while the sampler is being traced, compiled or exported (TorchScript, torch.compile, torch.export,
    ONNX), which need plain ATen ops: no pre-packed weights, no native calls."""
    return (
        torch.jit.is_tracing()
        or torch.compiler.is_compiling()
        or torch.compiler.is_exporting()
        or torch.onnx.is_in_onnx_export()
    )


def _weights_key(module: nn.Module) -> tuple:
    """Identity and version of every parameter: changes on in-place updates (optimiser steps, loading) and moves."""
    return tuple((p.data_ptr(), p._version) for p in module.parameters())
