"""Export a trained motion layer's whole sampler as one self-contained file (torch.export, TorchScript or ONNX).

``python -m dynfly.export ckpt_path=run/checkpoints/last.ckpt out=motion.pt2 [format=pt2|torchscript|onnx]``
``[steps=10] [tokens=M] [opset=17]``

Every argument is checked before the checkpoint is read: ``steps`` and ``tokens`` integers >= 1, ``opset``
(onnx only) an integer from 17 to the highest the installed torch's ONNX exporter supports, ``out`` not a folder
and its folder creatable. ``steps`` is refused for a head without a sampler (one without a ``steps`` attribute:
the regression and baseline heads ignore it).

Without ``format``, the extension of ``out`` names it (``.pt2``; ``.onnx``; ``.pt`` or ``.ts``: TorchScript; any other:
pt2); a ``format`` that contradicts a known extension is an error.

The exported program maps ``(context, target[, noise])`` -> ``waypoints``: every flow step, the B-spline decode
included; ``noise`` is an input (none for deterministic heads), so a run is reproducible.

- ``context``: float32 ``[B, D]`` (or ``[B, M, D]`` when the front-end emits tokens), ``target``: float32 ``[B, 3]``
  (body frame, metres), ``noise``: float32 ``[B, *noise_shape]`` (Spline-DiT: ``[B, n_ctrl, 3]``, standard normal);
  ``waypoints``: float32 ``[B, T, 3]``, body frame. The batch size is dynamic; the program runs float32 weights
  (a head's ``inference_dtype`` is a setting of dynfly's own sampler).
- pt2 (``torch.export``; TorchScript is deprecated from torch 2.13 on): ``torch.export.load(out).module()(context,
  target, noise)``. TorchScript: ``torch.jit.load(out)(context, target, noise)``. Both files carry ``dynfly.json``
  (shapes, steps, horizon) as an extra file. ONNX (opset >= 17): inputs / outputs named as above, e.g. with
  onnxruntime. None needs dynfly installed to run.
"""

from __future__ import annotations

import copy
import json
import warnings
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from dynfly.atomic import atomic_write
from dynfly.errors import ConfigError
from dynfly.export_arguments import (
    MIN_OPSET,
    check_arguments,
    check_steps_apply,
    make_parent,
    removed_on_error,
)
from dynfly.heads.base import TrajectoryHead
from dynfly.motion_layer import MotionLayer
from dynfly.types import Intent

#: head attributes of dynfly's own eager sampler, and the value a portable program needs: a bf16 weight copy, a
#: ``torch.compile``d loop (which torch.jit.trace / the ONNX exporter cannot trace) or a CUDA graph are not
#: carried into the file
PORTABLE_SAMPLER: dict[str, object] = {
    "inference_dtype": "float32",
    "torch_compile": False,
    "cuda_graph": False,
}

USAGE = """usage: python -m dynfly.export ckpt_path=CKPT out=FILE [format=pt2|torchscript|onnx] [steps=N] [tokens=M]
                               [opset=17]

Export a dynfly checkpoint's motion layer (its whole sampler) as one self-contained file.

  ckpt_path  a checkpoint written by python -m dynfly.train (required)
  out        the file to write (required); its extension names the format when format= is not given:
             .pt2 -> pt2 (torch.export), .onnx -> onnx, .pt / .ts -> torchscript, any other -> pt2
  format     pt2, torchscript or onnx (must agree with a .pt2 / .onnx / .pt / .ts extension)
  steps      sampler steps baked into the program, >= 1 (default: the head's; only heads with a sampler)
  tokens     context tokens M >= 1 for front-ends that emit [B, M, D] (default: the checkpoint's front-end's)
  opset      ONNX opset, 17 to the highest the installed torch supports (default 17; onnx only)"""


def noise_shape(head: TrajectoryHead) -> tuple[int, ...] | None:
    """Per-sample shape of ``head``'s sampler noise, or None for deterministic heads.

    A head may declare it as ``noise_shape``; otherwise a head with a sampler (a ``steps`` attribute, as the
    Spline-DiT and plugin flow heads keep) and ``n_ctrl`` control points uses ``(n_ctrl, 3)``, and the random
    baseline ``(horizon, 2)``. A sampler head with neither is a :class:`ConfigError`: exported without a noise
    input, its program would draw fresh noise inside, and equal inputs would give different waypoints.
    """
    declared = getattr(head, "noise_shape", None)
    if declared is not None:
        return tuple(int(s) for s in declared)
    from dynfly.heads import RandomHead

    if isinstance(head, RandomHead):
        return (int(head.horizon), 2)
    if getattr(head, "steps", None) is not None:
        if getattr(head, "n_ctrl", None) is None:
            raise ConfigError(
                f"export: the {type(head).__name__} has a sampler (steps) but declares no noise_shape: set "
                "self.noise_shape = (per-sample noise shape) so the file takes its noise as an input"
            )
        return (int(head.n_ctrl), 3)
    return None


class SamplerProgram(nn.Module):
    """``forward(context, target[, noise]) -> waypoints [B, T, 3]`` running ``head.generate`` with fixed ``steps``."""

    def __init__(self, head: TrajectoryHead, steps: int | None, with_noise: bool) -> None:
        super().__init__()
        self.head, self.steps, self.with_noise = head, steps, with_noise

    def forward(self, context: Tensor, target: Tensor, noise: Tensor | None = None) -> Tensor:
        return self.head.generate(
            Intent(context, target), steps=self.steps, noise=noise if self.with_noise else None
        )


def example_inputs(layer: MotionLayer, batch: int = 2, tokens: int | None = None) -> tuple[Tensor, ...]:
    """Zero / random example inputs of the exported program for ``layer`` (context, target[, noise])."""
    d = layer.context_dim
    if d < 1:
        raise ValueError("export: the head does not tell its context_dim; cannot build example inputs")
    gen = torch.Generator().manual_seed(0)
    shape = (batch, tokens, d) if tokens else (batch, d)
    context = torch.randn(*shape, generator=gen)
    target = torch.tensor([[5.0, 0.0, 0.0]]).repeat(batch, 1)
    ns = noise_shape(layer.head)
    if ns is None:
        return context, target
    return context, target, torch.randn(batch, *ns, generator=gen)


def export(
    layer: MotionLayer,
    out: str | Path,
    format: str | None = None,
    steps: int | None = None,
    tokens: int | None = None,
    opset: int | None = None,
) -> Path:
    """Write ``layer``'s sampler (``steps`` flow steps, None: the head's default) to ``out``; returns the path.

    ``format``: pt2, torchscript or onnx; None: the one ``out``'s extension names (see :func:`resolve_format`).
    ``opset``: onnx only (default :data:`MIN_OPSET`). Every argument is checked (:func:`check_arguments`,
    :func:`check_steps_apply`) before anything is traced."""
    args = check_arguments(out, format, steps, tokens, opset)
    check_steps_apply(layer.head, args.steps)
    make_parent(args.out)
    # float32, as dynfly.json says; the caller's layer stays where and as it was
    layer = copy.deepcopy(layer).cpu().float().eval()
    ns = noise_shape(layer.head)
    head = layer.head.requires_grad_(False)  # the file's outputs need no autograd
    # the eager sampler's fast paths stay out of the file
    for attribute, portable in PORTABLE_SAMPLER.items():
        if hasattr(head, attribute):
            setattr(head, attribute, portable)
    program = SamplerProgram(head, args.steps, ns is not None).eval()
    inputs = example_inputs(layer, batch=2, tokens=args.tokens)
    names = ["context", "target", "noise"][: len(inputs)]
    meta = {
        "inputs": {n: ["B", *list(x.shape[1:])] for n, x in zip(names, inputs)},
        "outputs": {"waypoints": ["B", layer.horizon, 3]},
        "steps": args.steps if args.steps is not None else getattr(layer.head, "steps", None),
        "horizon": layer.horizon,
        "frame": "body: x forward, y right, z down, metres",
        "noise": "standard normal" if ns is not None else None,
        "dtype": "float32",
    }
    fastpath = torch.backends.mha.get_fastpath_enabled()
    # heads built on nn.TransformerEncoderLayer (e.g. a plugin) would trace its fused inference kernel, which has
    # no ONNX / portable TorchScript form
    torch.backends.mha.set_fastpath_enabled(False)
    try:
        _write(program, inputs, names, args.out, args.format, args.opset or MIN_OPSET, meta)
    finally:
        torch.backends.mha.set_fastpath_enabled(fastpath)
    return args.out


def _write(
    program: nn.Module,
    inputs: tuple[Tensor, ...],
    names: list[str],
    out: Path,
    format: str,
    opset: int,
    meta: dict,
) -> None:
    with torch.no_grad(), warnings.catch_warnings():
        # the checks on the way read shapes that do not depend on the batch (control points, horizon, context
        # width): constants in the traced program, as they should be (the tests run the files at another batch
        # size than they were traced at)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        # the torch.export-based ONNX exporter needs onnxscript; the TorchScript-based one is chosen on purpose
        warnings.filterwarnings("ignore", message="You are using the legacy TorchScript-based ONNX export")
        # each format is written to a temporary sibling first: a failed re-export leaves the old file whole
        extra = {"dynfly.json": json.dumps(meta)}
        if format == "pt2":
            batch = torch.export.Dim("batch")
            exported = torch.export.export(program, inputs, dynamic_shapes=tuple({0: batch} for _ in inputs))
            atomic_write(out, lambda tmp: torch.export.save(exported, tmp, extra_files=extra))
        elif format == "torchscript":
            traced = torch.jit.trace(program, inputs, check_trace=False)
            atomic_write(out, lambda tmp: torch.jit.save(traced, str(tmp), _extra_files=extra))
        else:
            atomic_write(out, lambda tmp: _onnx_export(program, inputs, names, tmp, opset))


def _onnx_export(program: nn.Module, inputs: tuple, names: list[str], out: Path, opset: int) -> None:
    """The TorchScript-based ONNX exporter with a dynamic batch axis on every input and the output."""
    torch.onnx.export(
        program,
        inputs,
        str(out),
        input_names=names,
        output_names=["waypoints"],
        dynamic_axes={n: {0: "batch"} for n in [*names, "waypoints"]},
        opset_version=opset,
        dynamo=False,
    )


def main(argv: list[str] | None = None) -> Path:
    """``key=value`` arguments: ckpt_path, out, format (pt2, torchscript or onnx; default: from ``out``'s
    extension), steps, tokens (context tokens M), opset. ``-h`` / ``--help`` prints the usage.

    A bad argument, a missing or foreign checkpoint, or a format the extension contradicts exits with status 1 and
    one line naming it (``HYDRA_FULL_ERROR=1``: the traceback, as for the Hydra entry points)."""
    from dynfly.cli_arguments import key_value_arguments
    from dynfly.cli_errors import plain_errors

    with plain_errors("dynfly.export"):
        args = key_value_arguments(
            argv,
            USAGE,
            command="dynfly.export",
            known=("ckpt_path", "out", "format", "steps", "tokens", "opset"),
            required=("ckpt_path", "out"),
        )
        path, format = _run(args)
    print(f"dynfly.export: wrote {path} ({format})")
    return path


def _run(args: Any) -> tuple[Path, str]:
    """Check every argument, create ``out``'s folder, then read the checkpoint and export (the folders created
    are removed again when that fails). Returns the file written and its format."""
    checked = check_arguments(
        str(args.out), args.get("format"), args.get("steps"), args.get("tokens"), args.get("opset")
    )
    with removed_on_error(make_parent(checked.out)):
        layer = MotionLayer.from_checkpoint(args.ckpt_path)
        check_steps_apply(layer.head, checked.steps)
        tokens = checked.tokens
        if tokens is None:
            fe = layer.config.get("front_end", {})
            tokens = fe.get("tokens") if fe.get("context_tokens") else None
        path = export(
            layer, checked.out, checked.format, steps=checked.steps, tokens=tokens, opset=checked.opset
        )
    return path, checked.format


if __name__ == "__main__":
    main()
