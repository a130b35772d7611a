"""The dynamic-aware trajectory loss shared by every head (paper, Loss Design).

For a predicted trajectory ``Y_hat`` and an expert ``Y*`` ``[B, T, 3]`` (body frame, metres) and a local target
``g`` ``[B, 3]``, with finite-difference velocities ``v_t = y_{t+1} - y_t`` ``[B, T-1, 3]`` and accelerations
``a_t = y_{t+2} - 2 y_{t+1} + y_t`` ``[B, T-2, 3]``:

- ``pos``  SmoothL1(Y_hat, Y*)
- ``vel``  SmoothL1(V_hat, V*)
- ``acc``  SmoothL1(A_hat, A*) + alpha * mean_{b,t} |a_hat_t|^2           (0 when T = 2: no acceleration exists)
- ``head`` 1 - mean_{b,t} d_hat_t . d*_t with d = v / (|v| + eps)
- ``tar``  SmoothL1(y_hat_r, g), r = min(4, T - 1)
- ``vel_bound`` mean_{b,t} relu(|v_hat_t| - vel_max)^2, ``acc_bound`` likewise (only when a limit is set)

SmoothL1 is the element-wise mean (``beta`` = 1 by default). The total is the weighted sum with the ``fm`` weight
applied to the flow-matching term a flow head passes in. The paper's variants differ only in (vel, acc, head):
No Dyn (0, 0, 0), Weak (0.1, 0.025, 0.025), Base (0.2, 0.05, 0.05), Strong (0.4, 0.1, 0.1).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

from dynfly.errors import ConfigError
from dynfly.motion.precision import float32_under_autocast

#: trajectory terms always reported by :meth:`DynamicAwareLoss.terms`.
TRAJECTORY_TERMS: tuple[str, ...] = ("pos", "vel", "acc", "head", "tar")
#: terms a head passes in through ``extra``.
EXTRA_TERMS: tuple[str, ...] = ("fm",)
#: constructor arguments of :class:`DynamicAwareLoss` (the keys of ``conf/loss/dyn.yaml``).
CONFIG_KEYS: tuple[str, ...] = (
    *EXTRA_TERMS,
    *TRAJECTORY_TERMS,
    "alpha",
    "eps",
    "vel_max",
    "acc_max",
    "vel_bound",
    "acc_bound",
    "beta",
)


class DynamicAwareLoss:
    """Weights and constants of the dynamic-aware loss (a config object; it holds no parameters).

    ``fm, pos, vel, acc, head, tar``: term weights (paper: 1, 1, 0.2, 0.05, 0.05, 0.1).
    ``alpha``: weight of the squared-acceleration penalty inside ``acc``; ``eps``: heading normaliser.
    ``vel_max, acc_max``: hinge upper bounds on |v| and |a| per step (metres per step, per step^2), ``None`` = off;
    ``vel_bound, acc_bound``: their weights. ``beta``: the SmoothL1 transition point.
    A plain class rather than a dataclass so that Hydra's ``instantiate(..., dyn_loss=obj)`` passes it through
    unchanged instead of turning it into a config node.
    """

    fm: float
    pos: float
    vel: float
    acc: float
    head: float
    tar: float
    alpha: float
    eps: float
    vel_max: float | None
    acc_max: float | None
    vel_bound: float
    acc_bound: float
    beta: float

    def __init__(
        self,
        fm: float = 1.0,
        pos: float = 1.0,
        vel: float = 0.2,
        acc: float = 0.05,
        head: float = 0.05,
        tar: float = 0.1,
        alpha: float = 0.1,
        eps: float = 1e-6,
        vel_max: float | None = None,
        acc_max: float | None = None,
        vel_bound: float = 0.0,
        acc_bound: float = 0.0,
        beta: float = 1.0,
    ) -> None:
        given = dict(locals())
        for name in CONFIG_KEYS:
            value = given[name]
            if value is not None and (
                isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value)
            ):
                raise ConfigError(f"loss.{name}={value!r}: expected a finite number")
            setattr(self, name, None if value is None else float(value))
        self._validate()

    def _validate(self) -> None:
        for name in (*TRAJECTORY_TERMS, *EXTRA_TERMS, "alpha", "vel_bound", "acc_bound"):
            if getattr(self, name) < 0:
                raise ConfigError(f"loss.{name}={getattr(self, name)}: weights must be >= 0")
        for name in ("eps", "beta"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"loss.{name}={getattr(self, name)}: must be > 0")
        for limit, weight in (("vel_max", "vel_bound"), ("acc_max", "acc_bound")):
            if getattr(self, limit) is not None and getattr(self, limit) <= 0:
                raise ConfigError(
                    f"loss.{limit}={getattr(self, limit)}: an upper bound must be > 0 (or null)"
                )
            if getattr(self, weight) > 0 and getattr(self, limit) is None:
                raise ConfigError(f"loss.{weight}={getattr(self, weight)} needs loss.{limit} (it is null)")

    def config(self) -> dict[str, float | None]:
        """Every constructor argument and its value."""
        return {name: getattr(self, name) for name in CONFIG_KEYS}

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.config().items())
        return f"DynamicAwareLoss({args})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, DynamicAwareLoss) and self.config() == other.config()

    __hash__ = None  # type: ignore[assignment]

    @property
    def weights(self) -> dict[str, float]:
        """Weight of every term name that can appear in :meth:`terms` or ``extra``."""
        return {
            **{name: getattr(self, name) for name in (*EXTRA_TERMS, *TRAJECTORY_TERMS)},
            "vel_bound": self.vel_bound,
            "acc_bound": self.acc_bound,
        }

    @float32_under_autocast
    def terms(self, pred: Tensor, expert: Tensor, target: Tensor) -> dict[str, Tensor]:
        """Scalar terms for ``pred`` and ``expert`` ``[B, T, 3]`` and ``target`` ``[B, 3]``.

        Terms with zero weight are still reported (computed without autograd, so they cost no backward).
        ``vel_bound`` / ``acc_bound`` appear only when ``vel_max`` / ``acc_max`` is set.
        Under autocast (``bf16-mixed``) the inputs are cast to float32 and every term is computed with autocast
        disabled: finite differences of bf16 positions keep only a few digits.
        """
        _check_shapes(pred, expert, target)
        horizon = pred.shape[1]
        anchor = min(4, horizon - 1)
        weights = self.weights
        out: dict[str, Tensor] = {}

        def put(name: str, fn) -> None:
            if weights[name] > 0:
                out[name] = fn()
            else:
                with torch.no_grad():
                    out[name] = fn()

        v_hat, v_exp = pred.diff(dim=1), expert.diff(dim=1)
        put("pos", lambda: F.smooth_l1_loss(pred, expert, beta=self.beta))
        put("vel", lambda: F.smooth_l1_loss(v_hat, v_exp, beta=self.beta))
        if horizon >= 3:
            a_hat, a_exp = v_hat.diff(dim=1), v_exp.diff(dim=1)
            put(
                "acc",
                lambda: (
                    F.smooth_l1_loss(a_hat, a_exp, beta=self.beta) + self.alpha * a_hat.pow(2).sum(-1).mean()
                ),
            )
        else:
            out["acc"] = pred.new_zeros(())
        put("head", lambda: 1.0 - (_direction(v_hat, self.eps) * _direction(v_exp, self.eps)).sum(-1).mean())
        put("tar", lambda: F.smooth_l1_loss(pred[:, anchor], target, beta=self.beta))
        if self.vel_max is not None:
            put("vel_bound", lambda: _hinge_sq(v_hat, self.vel_max))
        if self.acc_max is not None:
            if horizon >= 3:
                put("acc_bound", lambda: _hinge_sq(v_hat.diff(dim=1), self.acc_max))
            else:
                out["acc_bound"] = pred.new_zeros(())
        return out

    def total(self, terms: dict[str, Tensor], extra: dict[str, Tensor] | None = None) -> Tensor:
        """Weighted sum of ``terms`` and ``extra`` (e.g. ``{"fm": fm_loss}``); zero-weight terms are skipped."""
        weights = self.weights
        parts = {**terms, **(extra or {})}
        unknown = sorted(set(parts) - set(weights))
        if unknown:
            raise KeyError(
                f"DynamicAwareLoss.total: no weight for term(s) {unknown}; known: {sorted(weights)}"
            )
        ref = next(iter(parts.values()))
        total = ref.new_zeros(())
        for name, value in parts.items():
            if weights[name] > 0:
                total = total + weights[name] * value
        return total

    def compute(
        self, pred: Tensor, expert: Tensor, target: Tensor, extra: dict[str, Tensor] | None = None
    ) -> dict[str, Tensor]:
        """:meth:`terms` plus ``extra`` plus ``"loss"`` (their weighted sum): what a head's ``loss`` returns."""
        terms = self.terms(pred, expert, target)
        out = {**(extra or {}), **terms}
        out["loss"] = self.total(terms, extra)
        return out


def _direction(v: Tensor, eps: float) -> Tensor:
    """``v / (|v| + eps)`` over the last axis."""
    return v / (v.norm(dim=-1, keepdim=True) + eps)


def _hinge_sq(x: Tensor, limit: float) -> Tensor:
    """Mean over batch and steps of ``relu(|x_t| - limit)^2``."""
    return F.relu(x.norm(dim=-1) - limit).pow(2).mean()


def _check_shapes(pred: Tensor, expert: Tensor, target: Tensor) -> None:
    if pred.dim() != 3 or pred.shape[-1] != 3 or pred.shape[1] < 2:
        raise ValueError(f"DynamicAwareLoss: pred must be [B, T, 3] with T >= 2, got {tuple(pred.shape)}")
    if expert.shape != pred.shape:
        raise ValueError(
            f"DynamicAwareLoss: expert waypoints {tuple(expert.shape)} do not match the prediction "
            f"{tuple(pred.shape)} (check `horizon`)"
        )
    if target.shape != (pred.shape[0], 3):
        raise ValueError(
            f"DynamicAwareLoss: target must be [B, 3] = {(pred.shape[0], 3)}, got {tuple(target.shape)}"
        )
