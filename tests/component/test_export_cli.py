"""``python -m dynfly.export``: the format follows the file's extension, a contradicting ``format=`` is an error,
``--help`` prints the usage, and a head with its eager fast paths on (torch.compile) still exports."""

from __future__ import annotations

import pytest
import torch
from ckpt_factory import make_checkpoint

from dynfly import export as export_mod
from dynfly.errors import ConfigError
from dynfly.export_arguments import resolve_format
from dynfly.motion_layer import MotionLayer

DATA = ["data=openuav", "data.source.root=unused"]


@pytest.fixture(scope="module")
def compiled_ckpt(tmp_path_factory):
    """A Spline-DiT checkpoint whose run had ``inference.torch_compile=true`` and ``cuda_graph=true``."""
    path = tmp_path_factory.mktemp("export_cli") / "dit.ckpt"
    overrides = [*DATA, "front_end=oracle", "head=spline_dit", "loss=dyn"]
    return make_checkpoint(path, [*overrides, "inference.torch_compile=true", "inference.cuda_graph=true"])[0]


@pytest.mark.parametrize(
    ("out", "fmt"),
    [
        ("m.pt2", "pt2"),
        ("m.onnx", "onnx"),
        ("m.ONNX", "onnx"),
        ("m.pt", "torchscript"),
        ("m.ts", "torchscript"),
    ],
)
def test_the_extension_names_the_format(out: str, fmt: str) -> None:
    assert resolve_format(out) == fmt
    assert resolve_format(out, fmt) == fmt


def test_other_extensions_default_to_pt2_or_take_any_format() -> None:
    assert resolve_format("motion") == "pt2" and resolve_format("m.bin") == "pt2"
    assert resolve_format("m.bin", "onnx") == "onnx"


def test_a_format_the_extension_contradicts_is_an_error() -> None:
    with pytest.raises(
        ConfigError, match=r"format=pt2 contradicts out='m.onnx', whose extension .onnx names onnx"
    ):
        resolve_format("m.onnx", "pt2")
    with pytest.raises(ConfigError, match="format='tflite': unknown"):
        resolve_format("m.pt2", "tflite")


def test_help_prints_the_usage(capsys: pytest.CaptureFixture) -> None:
    for flag in ("--help", "-h"):
        with pytest.raises(SystemExit) as stop:
            export_mod.main([flag])
        assert stop.value.code == 0
        out = capsys.readouterr().out
        assert (
            out.startswith("usage: python -m dynfly.export ckpt_path=CKPT out=FILE") and "unknown" not in out
        )


def test_contradiction_and_missing_checkpoint_stop_with_one_line(tmp_path, compiled_ckpt) -> None:
    with pytest.raises(SystemExit, match=r"^dynfly.export: error: format=torchscript contradicts out="):
        export_mod.main([f"ckpt_path={compiled_ckpt}", f"out={tmp_path / 'm.onnx'}", "format=torchscript"])
    with pytest.raises(
        SystemExit, match=r"^dynfly.export: error: ckpt_path='.*absent.ckpt': no such checkpoint"
    ):
        export_mod.main([f"ckpt_path={tmp_path / 'absent.ckpt'}", f"out={tmp_path / 'm.pt2'}"])
    assert not list(tmp_path.iterdir())


def test_out_onnx_without_format_writes_onnx(tmp_path, compiled_ckpt, capsys: pytest.CaptureFixture) -> None:
    """Also: the checkpoint's torch_compile / cuda_graph are reset on the exported copy (tracing a
    torch.compile'd sampler fails), while the layer itself keeps them."""
    path = export_mod.main([f"ckpt_path={compiled_ckpt}", f"out={tmp_path / 'm.onnx'}", "steps=2"])
    assert capsys.readouterr().out.strip() == f"dynfly.export: wrote {path} (onnx)"
    with open(path, "rb") as f:  # an ONNX protobuf, not a pt2 zip archive
        head = f.read(4)
    assert not head.startswith(b"PK") and path.stat().st_size > 1000
    onnx = pytest.importorskip("onnx")
    onnx.checker.check_model(onnx.load(str(path)))


def test_a_torch_compile_checkpoint_exports_to_torchscript(tmp_path, compiled_ckpt) -> None:
    layer = MotionLayer.from_checkpoint(compiled_ckpt)
    assert layer.head.torch_compile and layer.head.cuda_graph
    out = export_mod.export(layer, tmp_path / "m.pt", steps=2)
    assert layer.head.torch_compile and layer.head.cuda_graph  # the layer itself is untouched
    program = torch.jit.load(str(out))
    g = torch.Generator().manual_seed(0)
    context, target, noise = (
        torch.randn(3, 16, generator=g),
        torch.randn(3, 3, generator=g),
        torch.randn(3, 8, 3),
    )
    layer.head.torch_compile = False  # the eager reference, without compiling on the CPU
    torch.testing.assert_close(program(context, target, noise), layer.generate(context, target, 2, noise))
