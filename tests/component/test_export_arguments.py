"""``python -m dynfly.export``: every bad argument is one line naming it, found before the checkpoint is read;
``opset`` is for onnx only and bounded by the installed exporter; ``steps`` only for heads with a sampler."""

from __future__ import annotations

import json

import pytest
import torch
from ckpt_factory import make_checkpoint

from dynfly import export as export_mod
from dynfly.errors import ConfigError
from dynfly.export_arguments import max_opset
from dynfly.motion_layer import MotionLayer

DATA = ["data=openuav", "data.source.root=unused", "front_end=oracle"]


@pytest.fixture(scope="module")
def ckpts(tmp_path_factory) -> dict[str, object]:
    """A Spline-DiT (a sampler with ``steps``) and an MLP (no sampler) checkpoint."""
    folder = tmp_path_factory.mktemp("export_arguments")
    return {
        "dit": make_checkpoint(folder / "dit.ckpt", [*DATA, "head=spline_dit", "loss=dyn"])[0],
        "mlp": make_checkpoint(folder / "mlp.ckpt", [*DATA, "head=mlp", "loss=no_dyn"])[0],
    }


def stops(argv: list[str]) -> str:
    """The one line ``main(argv)`` stops with."""
    with pytest.raises(SystemExit) as stop:
        export_mod.main(argv)
    message = str(stop.value.code)
    assert "\n" not in message
    return message


@pytest.mark.parametrize(
    ("argument", "expected"),
    [
        ("tokens=-1", "tokens=-1: expected an integer >= 1 (or null)"),
        ("tokens=0", "tokens=0: expected an integer >= 1 (or null)"),
        ("tokens=abc", "tokens='abc': expected an integer >= 1 (or null)"),
        ("tokens=2.5", "tokens=2.5: expected an integer >= 1 (or null)"),
        ("steps=0", "steps=0: expected an integer >= 1 (or null)"),
        ("steps=abc", "steps='abc': expected an integer >= 1 (or null)"),
        ("steps=true", "steps=True: expected an integer >= 1 (or null)"),
        ("opset=5", "opset=5: only the onnx format takes an opset; out='{out}' is exported as pt2"),
        ("opset=30", "opset=30: only the onnx format takes an opset; out='{out}' is exported as pt2"),
    ],
)
def test_a_bad_argument_is_named_before_the_checkpoint_is_read(
    tmp_path, argument: str, expected: str
) -> None:
    """The checkpoint does not exist: a message about the argument proves it was checked first."""
    out = tmp_path / "new" / "m.pt2"
    message = stops([f"ckpt_path={tmp_path / 'absent.ckpt'}", f"out={out}", argument])
    assert message.startswith(f"dynfly.export: error: {expected.format(out=out)}")
    assert not list(tmp_path.iterdir())  # nothing created


@pytest.mark.parametrize("opset", ["abc", "16", "25", "99", "2.5"])
def test_an_onnx_opset_out_of_the_exporters_range_is_named(tmp_path, opset: str) -> None:
    highest = max_opset()
    assert 17 <= highest < 25  # torch 2.13: 20 (TorchScript-based exporter); 25 and 99 are past any exporter
    message = stops([f"ckpt_path={tmp_path / 'absent.ckpt'}", f"out={tmp_path / 'm.onnx'}", f"opset={opset}"])
    value = repr(opset) if not opset.replace(".", "").isdigit() else opset
    assert message.startswith(
        f"dynfly.export: error: opset={value}: the ONNX export needs an integer opset >= 17 and <= {highest} "
        f"({highest}: the highest the ONNX exporter of the installed torch {torch.__version__} supports)"
    )


def test_the_exporters_highest_opset_is_accepted(tmp_path, ckpts) -> None:
    onnx = pytest.importorskip("onnx")
    highest = max_opset()
    path = export_mod.main([f"ckpt_path={ckpts['mlp']}", f"out={tmp_path / 'm.onnx'}", f"opset={highest}"])
    assert [op.version for op in onnx.load(str(path)).opset_import if op.domain in ("", "ai.onnx")] == [
        highest
    ]


def test_an_existing_folder_as_out_is_named_before_loading(tmp_path) -> None:
    (tmp_path / "folder").mkdir()
    message = stops([f"ckpt_path={tmp_path / 'absent.ckpt'}", f"out={tmp_path / 'folder'}"])
    assert message == (
        f"dynfly.export: error: out='{tmp_path / 'folder'}' is a folder; name the file to write, e.g. "
        f"'{tmp_path / 'folder' / 'motion.pt2'}'"
    )


def test_an_out_whose_folder_cannot_be_created_is_named(tmp_path) -> None:
    message = stops([f"ckpt_path={tmp_path / 'absent.ckpt'}", "out=/proc/x/m.pt2"])
    assert message.startswith("dynfly.export: error: out='/proc/x/m.pt2': cannot create its folder '/proc/x'")
    (tmp_path / "file").write_text("")
    message = stops([f"ckpt_path={tmp_path / 'absent.ckpt'}", f"out={tmp_path / 'file' / 'm.pt2'}"])
    assert (
        message
        == f"dynfly.export: error: out='{tmp_path / 'file' / 'm.pt2'}': '{tmp_path / 'file'}' is a file, not a folder"
    )


def test_a_folder_made_for_out_is_removed_when_the_checkpoint_is_missing(tmp_path) -> None:
    message = stops([f"ckpt_path={tmp_path / 'absent.ckpt'}", f"out={tmp_path / 'a' / 'b' / 'm.pt2'}"])
    assert "no such checkpoint" in message
    assert not (tmp_path / "a").exists()


def test_steps_for_a_head_without_a_sampler_is_an_error(tmp_path, ckpts) -> None:
    for steps in ("3", "10"):
        message = stops([f"ckpt_path={ckpts['mlp']}", f"out={tmp_path / 'm.pt2'}", f"steps={steps}"])
        assert message == (
            f"dynfly.export: error: steps={steps}: the head MLPHead has no sampler (its generate ignores steps); "
            "drop steps="
        )
    assert not list(tmp_path.iterdir())
    layer = MotionLayer.from_checkpoint(ckpts["mlp"])
    with pytest.raises(ConfigError, match=r"^steps=2: the head MLPHead has no sampler"):
        export_mod.export(layer, tmp_path / "m.pt2", steps=2)
    extra = {"dynfly.json": ""}  # without steps=, dynfly.json says the head has none
    torch.jit.load(str(export_mod.export(layer, tmp_path / "m.pt")), _extra_files=extra)
    assert json.loads(extra["dynfly.json"])["steps"] is None


def test_the_python_api_checks_the_same_arguments(tmp_path, ckpts) -> None:
    layer = MotionLayer.from_checkpoint(ckpts["dit"])
    with pytest.raises(ConfigError, match=r"^steps=0: expected an integer >= 1 \(or null\)"):
        export_mod.export(layer, tmp_path / "m.pt2", steps=0)  # was head.steps=0, from inside the trace
    with pytest.raises(ConfigError, match=r"^tokens=-1: expected an integer >= 1"):
        export_mod.export(layer, tmp_path / "m.pt2", tokens=-1)
    with pytest.raises(
        ConfigError, match=r"^opset=17: only the onnx format takes an opset; .* as torchscript"
    ):
        export_mod.export(layer, tmp_path / "m.pt", opset=17)
    above = max_opset() + 1
    with pytest.raises(
        ConfigError, match=rf"^opset={above}: the ONNX export needs an integer opset >= 17 and <="
    ):
        export_mod.export(layer, tmp_path / "m.onnx", opset=above)
    assert not list(tmp_path.iterdir())
