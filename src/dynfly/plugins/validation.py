"""Loading and checking heads and front-ends, with one clear :class:`PluginError` per problem.

Every message starts with where the code comes from (:func:`origin_of`: the plugin, its source and file) and,
when known, the yaml that selected it, then states the problem. torch and dynfly's model code are imported only
inside the functions, so importing this module stays cheap (the Hydra search-path hook imports it).
"""

from __future__ import annotations

import importlib
import sysconfig
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

from dynfly.plugins.catalog import option_file
from dynfly.plugins.discovery import SOURCE_BUILTIN, Discovery, activate, discover, is_within, locate_module
from dynfly.plugins.errors import PluginError

if TYPE_CHECKING:
    from torch import nn

#: batch size of the dummy intent the contract check runs on.
CHECK_BATCH = 2
#: tokens M of the dummy token context ``[B, M, D]`` a plugin head is also checked on (:func:`instantiate_head`).
CHECK_TOKENS = 3


def origin_of(target: str, discovery: Discovery | None = None) -> str:
    """Where the code of a ``_target_`` (``"pkg.module.Class"``) lives, found without importing it.

    ``"plugin 'NAME' (SOURCE: FOLDER), file FILE"`` for plugin code, exactly ``"built-in"`` (``SOURCE_BUILTIN``) for
    dynfly's own, ``"module 'NAME', file FILE"`` for any other code, ``"module 'NAME' (not on the import path)"``
    when it cannot be found.
    """
    parts = target.split(".")
    for i in range(len(parts) - 1, 0, -1):
        module = ".".join(parts[:i])
        location = locate_module(module)
        if location is None:
            continue
        discovery = discover() if discovery is None else discovery
        for plugin in discovery.plugins:
            if is_within(location, plugin.folder):
                return f"{plugin.describe()}, file {location}"
        dynfly_file = locate_module("dynfly")
        if dynfly_file is not None and is_within(location, dynfly_file.parent):
            return SOURCE_BUILTIN
        return f"module {module!r}, file {location}"
    return f"module {parts[0]!r} (not on the import path)"


def resolve_target(target: str, origin: str | None = None) -> Any:
    """Import the object a ``_target_`` names; :class:`PluginError` when its module fails to import or lacks it.

    The plugins found now are activated first (their code folders appended to ``sys.path``), so a plugin root
    added after ``dynfly.plugins`` was imported (``DYNFLY_PLUGIN_PATH`` set later) resolves too.
    """
    if not isinstance(target, str) or not target or any(not p.isidentifier() for p in target.split(".")):
        where = origin if origin is not None else "config"
        raise PluginError(
            f"{where}: _target_ {target!r} is not a dotted Python path like 'package.module.Class'"
        )
    discovery = discover()
    activate(discovery.usable)
    origin = origin_of(target, discovery) if origin is None else origin
    parts = target.split(".")
    for i in range(len(parts) - 1, 0, -1):
        module_name = ".".join(parts[:i])
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name is not None and (module_name == exc.name or module_name.startswith(exc.name + ".")):
                continue  # this prefix is not a module: try a shorter one
            raise PluginError(f"{origin}: importing module {module_name!r} failed: {_describe(exc)}") from exc
        except Exception as exc:
            raise PluginError(f"{origin}: importing module {module_name!r} failed: {_describe(exc)}") from exc
        obj: Any = module
        for attr in parts[i:]:
            if not hasattr(obj, attr):
                where = getattr(module, "__file__", None) or module_name
                raise PluginError(
                    f"{origin}: _target_ {target!r} cannot be resolved: {module_name!r} ({where}) has no "
                    f"attribute {'.'.join(parts[i:])!r}"
                )
            obj = getattr(obj, attr)
        return obj
    raise PluginError(
        f"{origin}: _target_ {target!r} cannot be resolved: no module {parts[0]!r} on the import path "
        f"(a plugin's code must sit in its folder; check the plugin folder and DYNFLY_PLUGIN_PATH)"
    )


def describe_config(group: str, target: str | None, option: str | None = None) -> str:
    """Origin of ``target`` plus the yaml of ``group=option`` (or the plugin yaml naming ``target``), if found."""
    origin = origin_of(target) if target else f"{group} config"
    found = option_file(group, option, target)
    if found is not None:
        origin += f", config {group}={found.name} ({found.file})"
    return origin


def check_head(
    head: nn.Module, context_dim: int, horizon: int, origin: str, *, tokens: int | None = None
) -> None:
    """Run the :class:`~dynfly.heads.base.TrajectoryHead` contract on dummy intents of B = 2 (and B = 3).

    Checks: a ``TrajectoryHead`` subclass that implements ``loss`` and ``generate``; ``head.horizon == horizon``;
    ``generate(Intent(context [2, D], target [2, 3]))`` (and, when ``tokens`` is set, ``[3, tokens, D]`` tokens: a
    second batch size too, so a head that hard-codes one fails here, not in training) returns finite
    ``[B, horizon, 3]``; ``loss(intent, expert [B, horizon, 3])`` on the same intents returns a dict whose
    ``"loss"`` is a finite scalar (carrying a gradient when the head has trainable parameters). The head's RNG
    streams, buffers and train/eval mode are restored afterwards. Raises :class:`PluginError` naming ``origin``.
    """
    import torch

    _check_declared(head, horizon, origin)
    name = type(head).__qualname__
    device, dtype = _placement(head)
    with torch.random.fork_rng(devices=[device] if device.type == "cuda" else []), _restored(head):
        torch.manual_seed(0)
        cases = _dummy_cases(context_dim, horizon, tokens, device, dtype)
        head.eval()
        for intent, _ in cases:
            what = f"{name}.generate({_shapes(intent)})"
            with torch.no_grad():
                out = _call(origin, what, lambda i=intent: head.generate(i))
            _check_waypoints(origin, name, out, intent, horizon)
        head.train()
        for intent, expert in cases:
            with torch.enable_grad():
                what = f"{name}.loss({_shapes(intent)}, expert)"
                terms = _call(origin, what, lambda i=intent, e=expert: head.loss(i, e))
            _check_terms(origin, name, head, terms)


def _check_declared(head: nn.Module, horizon: int, origin: str) -> None:
    """What the contract asks of the class itself: a TrajectoryHead implementing loss and generate, and the
    run's horizon stored as ``head.horizon``."""
    from dynfly.heads.base import TrajectoryHead

    name = type(head).__qualname__
    if not isinstance(head, TrajectoryHead):
        raise PluginError(
            f"{origin}: {name} is not a dynfly.heads.base.TrajectoryHead subclass "
            f"(bases: {', '.join(b.__qualname__ for b in type(head).__mro__[1:])})"
        )
    for method in ("loss", "generate"):
        if getattr(type(head), method, None) is getattr(TrajectoryHead, method):
            raise PluginError(
                f"{origin}: {name} does not implement {method}() of the TrajectoryHead contract"
            )
    own_horizon = getattr(head, "horizon", None)
    if own_horizon != horizon:
        raise PluginError(
            f"{origin}: {name}.horizon = {own_horizon!r}, expected {horizon} (set `horizon: ${{horizon}}` in its "
            f"yaml and store it as self.horizon)"
        )


def _placement(head: nn.Module) -> tuple[Any, Any]:
    """The device and floating dtype of the head's first parameter (or buffer); the CPU and float32 for none."""
    import torch

    tensor = next(iter(head.parameters()), None)
    tensor = next(iter(head.buffers()), None) if tensor is None else tensor
    device = tensor.device if tensor is not None else torch.device("cpu")
    dtype = tensor.dtype if tensor is not None and tensor.is_floating_point() else torch.float32
    return device, dtype


def _dummy_cases(
    context_dim: int, horizon: int, tokens: int | None, device: Any, dtype: Any
) -> list[tuple[Any, Any]]:
    """``(intent, expert [B, horizon, 3])`` per checked batch: a ``[2, D]`` context, and when ``tokens`` is set a
    ``[3, tokens, D]`` token context, each with a ``[B, 3]`` target, drawn from the current RNG."""
    import torch

    from dynfly.types import Intent

    cases = []
    for b in [CHECK_BATCH] if tokens is None else [CHECK_BATCH, CHECK_BATCH + 1]:
        context = torch.randn(b, context_dim, device=device, dtype=dtype)
        if b != CHECK_BATCH:
            context = context[:, None].expand(-1, tokens, -1).contiguous()
        target = torch.randn(b, 3, device=device, dtype=dtype)
        cases.append((Intent(context, target), torch.randn(b, horizon, 3, device=device, dtype=dtype)))
    return cases


@contextmanager
def _restored(head: nn.Module) -> Iterator[None]:
    """The head's buffers and the train / eval mode of each of its modules as they were before the block,
    whatever the block did."""
    import torch

    from dynfly.module_modes import evaluating

    buffers = {key: value.detach().clone() for key, value in head.named_buffers()}
    try:
        with evaluating(head):
            yield
    finally:
        with torch.no_grad():
            for key, value in head.named_buffers():
                if key in buffers:
                    value.copy_(buffers[key])


def check_front_end(front_end: nn.Module, origin: str) -> None:
    """A :class:`~dynfly.front_ends.base.FrontEnd` subclass implementing ``forward``, with an int ``context_dim``."""
    from dynfly.front_ends.base import FrontEnd

    name = type(front_end).__qualname__
    if not isinstance(front_end, FrontEnd):
        raise PluginError(f"{origin}: {name} is not a dynfly.front_ends.base.FrontEnd subclass")
    if type(front_end).forward is FrontEnd.forward:
        raise PluginError(
            f"{origin}: {name} does not implement forward(batch) -> Intent of the FrontEnd contract"
        )
    dim = getattr(front_end, "context_dim", None)
    if isinstance(dim, bool) or not isinstance(dim, int) or dim < 1:
        raise PluginError(
            f"{origin}: {name}.context_dim = {dim!r}; expected a positive int (D of the context)"
        )


def instantiate_head(
    cfg: Any, *, dyn_loss: Any, context_dim: int, horizon: int, option: str | None = None
) -> nn.Module:
    """``hydra.utils.instantiate(cfg, dyn_loss=dyn_loss)`` then :func:`check_head` on a ``[B, D]`` and a token
    ``[B, CHECK_TOKENS, D]`` context (the contract allows both); every failure a PluginError.

    ``cfg``: the composed ``head`` node; ``option``: its option name (``hydra.runtime.choices.head``), used to
    name the yaml in messages.
    """
    head = _instantiate("head", cfg, option, dyn_loss=dyn_loss)
    origin = describe_config("head", _target(cfg), option)
    check_head(head, context_dim, horizon, origin, tokens=CHECK_TOKENS)
    return head


def instantiate_front_end(cfg: Any, *, option: str | None = None) -> nn.Module:
    """``hydra.utils.instantiate(cfg)`` then :func:`check_front_end`; every failure a PluginError."""
    front_end = _instantiate("front_end", cfg, option)
    check_front_end(front_end, describe_config("front_end", _target(cfg), option))
    return front_end


def _instantiate(group: str, cfg: Any, option: str | None, **kwargs: Any) -> Any:
    import hydra.utils

    target = _target(cfg)
    if target is None:
        raise PluginError(f"{describe_config(group, None, option)}: the {group} config has no _target_")
    origin = describe_config(group, target, option)
    resolve_target(target, origin)
    try:
        return hydra.utils.instantiate(cfg, **kwargs)
    except Exception as exc:
        cause = exc.__cause__ or exc
        raise PluginError(f"{origin}: constructing {target} failed: {_describe(cause)}") from exc


def _target(cfg: Any) -> str | None:
    try:
        target = cfg.get("_target_")
    except AttributeError:
        return None
    return None if target is None else str(target)


def _call(origin: str, what: str, fn: Callable[[], Any]) -> Any:
    try:
        return fn()
    except PluginError:
        raise
    except Exception as exc:
        raise PluginError(f"{origin}: {what} raised {_describe(exc)}") from exc


def _check_waypoints(origin: str, name: str, out: Any, intent: Any, horizon: int) -> None:
    import torch

    shapes = _shapes(intent)
    expected = (intent.context.shape[0], horizon, 3)
    if not isinstance(out, torch.Tensor):
        raise PluginError(f"{origin}: {name}.generate({shapes}) returned {type(out).__name__}, not a Tensor")
    if tuple(out.shape) != expected:
        raise PluginError(
            f"{origin}: {name}.generate({shapes}) returned shape {tuple(out.shape)}; the contract is "
            f"[B, T, 3] = {expected} with T = horizon = {horizon}"
        )
    if not torch.isfinite(out).all():
        raise PluginError(f"{origin}: {name}.generate({shapes}) returned non-finite waypoints")


def _shapes(intent: Any) -> str:
    """``Intent(context [2, D], target [2, 3])``: the dummy intent as messages name it."""
    return f"Intent(context {list(intent.context.shape)}, target {list(intent.target.shape)})"


def _check_terms(origin: str, name: str, head: nn.Module, terms: Any) -> None:
    import torch

    what = f"{name}.loss(intent, expert)"
    if not isinstance(terms, dict) or "loss" not in terms:
        keys = sorted(terms) if isinstance(terms, dict) else type(terms).__name__
        raise PluginError(
            f"{origin}: {what} must return a dict with the key 'loss' (the optimised sum); got {keys}"
        )
    loss = terms["loss"]
    if not isinstance(loss, torch.Tensor) or loss.numel() != 1:
        shape = tuple(loss.shape) if isinstance(loss, torch.Tensor) else type(loss).__name__
        raise PluginError(f"{origin}: {what}['loss'] must be a scalar Tensor, got {shape}")
    if not torch.isfinite(loss).all():
        raise PluginError(f"{origin}: {what}['loss'] is not finite ({loss.item()}) on a dummy batch")
    trainable = getattr(head, "trainable", True) and any(p.requires_grad for p in head.parameters())
    if trainable and not loss.requires_grad:
        raise PluginError(
            f"{origin}: {what}['loss'] carries no gradient although {name} has trainable parameters "
            f"(set `trainable = False` on heads that learn nothing)"
        )


def _describe(exc: BaseException) -> str:
    """``Type: message (at FILE, line N)``: the innermost frame in user code (not the standard library, not an
    installed package, not the import machinery), else the innermost frame."""
    text = f"{type(exc).__name__}: {exc}"
    if isinstance(exc, SyntaxError) and exc.filename:
        return f"{type(exc).__name__}: {exc.msg} (at {exc.filename}, line {exc.lineno})"
    frames = traceback.extract_tb(exc.__traceback__)
    library = (
        sysconfig.get_paths()["stdlib"],
        sysconfig.get_paths()["purelib"],
        sysconfig.get_paths()["platlib"],
    )
    own = [f for f in frames if not f.filename.startswith(("<", *library))]
    frame = (own or frames or [None])[-1]
    if frame is not None:
        text += f" (at {frame.filename}, line {frame.lineno})"
    return text
