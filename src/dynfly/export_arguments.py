"""The arguments of ``python -m dynfly.export`` (and of :func:`dynfly.export.export`), checked before anything is
read or traced: each bad one is a :class:`~dynfly.errors.ConfigError` naming it and its value."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import torch

from dynfly.checks import count
from dynfly.errors import ConfigError
from dynfly.heads.base import TrajectoryHead

#: the lowest ONNX opset the export supports, and the one it uses when ``opset`` is not given
MIN_OPSET = 17
FORMATS: tuple[str, ...] = ("pt2", "torchscript", "onnx")
#: file extension -> the format it names
EXTENSIONS: dict[str, str] = {".pt2": "pt2", ".onnx": "onnx", ".pt": "torchscript", ".ts": "torchscript"}


def resolve_format(out: str | Path, format: str | None = None) -> str:
    """The export format of ``out``: ``format`` when given (checked against a known extension of ``out``), else
    the one the extension names (pt2 for any other); a :class:`ConfigError` names the contradiction."""
    suffix = Path(out).suffix.lower()
    implied = EXTENSIONS.get(suffix)
    if format is None:
        return implied or "pt2"
    format = str(format)
    if format not in FORMATS:
        raise ConfigError(f"format={format!r}: unknown; known: {', '.join(FORMATS)}")
    if implied is not None and implied != format:
        known = ", ".join(f"{ext} = {fmt}" for ext, fmt in EXTENSIONS.items())
        raise ConfigError(
            f"format={format} contradicts out={str(out)!r}, whose extension {suffix} names {implied} ({known}); "
            f"drop format= or name the file for {format}"
        )
    return format


def max_opset() -> int:
    """The highest opset the ONNX exporter used here (TorchScript-based, ``dynamo=False``) supports.

    torch has no public constant for it: ``torch.onnx._constants.ONNX_TORCHSCRIPT_EXPORTER_MAX_OPSET`` (20 in torch
    2.13, which warns "not supported" above it and fails above ``ONNX_MAX_OPSET`` = 23); older torch only has
    ``ONNX_MAX_OPSET``."""
    try:
        from torch.onnx import _constants
    except ImportError:  # pragma: no cover - every torch with torch.onnx has it
        return MIN_OPSET
    highest = getattr(_constants, "ONNX_TORCHSCRIPT_EXPORTER_MAX_OPSET", None)
    return int(highest if highest is not None else getattr(_constants, "ONNX_MAX_OPSET", MIN_OPSET))


def check_opset(opset: object, format: str, out: str | Path) -> int | None:
    """``opset`` for ``format``: None (leave it out) for pt2 / torchscript, an integer from :data:`MIN_OPSET` to
    :func:`max_opset` for onnx (default :data:`MIN_OPSET`); a :class:`ConfigError` names the value."""
    if format != "onnx":
        if opset is not None:
            raise ConfigError(
                f"opset={opset!r}: only the onnx format takes an opset; out={str(out)!r} is exported as {format} "
                f"(drop opset=, or export to a .onnx file)"
            )
        return None
    if opset is None:
        return MIN_OPSET
    highest = max_opset()
    if isinstance(opset, bool) or not isinstance(opset, int) or not MIN_OPSET <= opset <= highest:
        raise ConfigError(
            f"opset={opset!r}: the ONNX export needs an integer opset >= {MIN_OPSET} and <= {highest} ({highest}: "
            f"the highest the ONNX exporter of the installed torch {torch.__version__} supports)"
        )
    return int(opset)


def check_out(out: str | Path) -> Path:
    """``out`` as a Path, if it can be written: not a folder, and the nearest existing folder above it a folder
    (a missing one is created on writing) that is writable; a :class:`ConfigError` names ``out``."""
    path = Path(str(out))
    if path.is_dir():
        raise ConfigError(
            f"out={str(out)!r} is a folder; name the file to write, e.g. {str(path / 'motion.pt2')!r}"
        )
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise ConfigError(f"out={str(out)!r}: {str(parent)!r} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"out={str(out)!r}: the folder {str(parent)!r} is not writable")
    return path


def make_parent(out: Path) -> list[Path]:
    """Create the missing folders above ``out``; returns those created (outermost first). A folder that cannot be
    created (e.g. under ``/proc``) is a :class:`ConfigError` naming ``out``."""
    missing = [p for p in reversed(out.parents) if not p.exists()]
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(
            f"out={str(out)!r}: cannot create its folder {str(out.parent)!r} ({exc.strerror or exc})"
        ) from exc
    return missing


@contextmanager
def removed_on_error(folders: list[Path]) -> Iterator[None]:
    """Remove ``folders`` (made by :func:`make_parent`, outermost first) again when the block fails, if empty."""
    try:
        yield
    except BaseException:
        for folder in reversed(folders):
            try:
                folder.rmdir()
            except OSError:
                break
        raise


@dataclass(frozen=True)
class Arguments:
    """The checked arguments of an export (see :func:`check_arguments`)."""

    out: Path
    format: str
    steps: int | None
    tokens: int | None
    opset: int | None


def check_arguments(
    out: str | Path, format: str | None, steps: object, tokens: object, opset: object
) -> Arguments:
    """Every argument of an export checked, none of them needing the checkpoint; the first bad one raises a
    :class:`ConfigError` naming it and its value."""
    format = resolve_format(out, format)
    return Arguments(
        out=check_out(out),
        format=format,
        steps=count("steps", steps, 1, optional=True),
        tokens=count("tokens", tokens, 1, optional=True),
        opset=check_opset(opset, format, out),
    )


def check_steps_apply(head: TrajectoryHead, steps: int | None) -> None:
    """``steps`` only for a head with a sampler (a ``steps`` attribute, as the Spline-DiT has): the others'
    ``generate`` ignores it, and the file's dynfly.json would record a setting that does nothing."""
    if steps is not None and getattr(head, "steps", None) is None:
        raise ConfigError(
            f"steps={steps}: the head {type(head).__name__} has no sampler (its generate ignores steps); "
            f"drop steps="
        )
