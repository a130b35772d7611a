"""The exported sampler (TorchScript, ONNX) matches eager generation, at another batch size, without dynfly."""

from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
import torch
from ckpt_factory import make_checkpoint

from dynfly import export as export_mod
from dynfly.motion_layer import MotionLayer

DATA = ["data=openuav", "data.source.root=unused"]


@pytest.fixture(scope="module")
def dit_ckpt(tmp_path_factory):
    torch.set_num_threads(1)
    path = tmp_path_factory.mktemp("export") / "dit.ckpt"
    return make_checkpoint(path, [*DATA, "front_end=oracle", "head=spline_dit", "loss=dyn"])[0]


def _inputs(batch: int, seed: int = 3):
    g = torch.Generator().manual_seed(seed)
    return (
        torch.randn(batch, 16, generator=g),
        torch.randn(batch, 3, generator=g) * 3,
        torch.randn(batch, 8, 3, generator=g),
    )


def _outputs_without_dynfly(loader: str, batches: dict[int, tuple[torch.Tensor, ...]], tmp_path) -> dict:
    """Run an exported file in a fresh interpreter where ``import dynfly`` fails: ``loader`` is the expression that
    loads the program (``torch`` imported); its waypoints for each batch's (context, target, noise), by batch."""
    for batch, tensors in batches.items():
        for name, value in zip(("ctx", "tgt", "noise"), tensors):
            np.save(tmp_path / f"{name}{batch}.npy", value.numpy())
    code = (
        "import sys; sys.modules['dynfly'] = None\n"
        "import numpy as np, torch\n"
        f"program = {loader}\n"
        f"for b in {tuple(batches)}:\n"
        f"    a = [torch.from_numpy(np.load({str(tmp_path)!r} + f'/{{n}}{{b}}.npy')) for n in ('ctx', 'tgt', 'noise')]\n"
        f"    np.save({str(tmp_path)!r} + f'/out{{b}}.npy', program(*a).numpy())\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=300)
    return {batch: np.load(tmp_path / f"out{batch}.npy") for batch in batches}


def test_torchscript_matches_eager_without_dynfly(dit_ckpt, tmp_path):
    out = export_mod.main(
        [f"ckpt_path={dit_ckpt}", "format=torchscript", f"out={tmp_path / 'm.pt'}", "steps=6"]
    )
    layer = MotionLayer.from_checkpoint(dit_ckpt)
    context, target, noise = _inputs(5)  # traced at batch 2, run at 5
    expected = layer.generate(context, target, steps=6, noise=noise)
    extra = {"dynfly.json": ""}
    program = torch.jit.load(str(out), _extra_files=extra)
    torch.testing.assert_close(program(context, target, noise), expected, atol=1e-5, rtol=1e-4)
    meta = json.loads(extra["dynfly.json"])
    assert meta["steps"] == 6 and meta["inputs"]["noise"] == ["B", 8, 3] and meta["horizon"] == 7
    got = _outputs_without_dynfly(f"torch.jit.load({str(out)!r})", {5: (context, target, noise)}, tmp_path)
    np.testing.assert_allclose(got[5], expected.numpy(), atol=1e-5, rtol=1e-4)


def test_pt2_matches_eager_at_any_batch_size_without_dynfly(dit_ckpt, tmp_path):
    """The default format: a ``torch.export`` program, traced at batch 2, run at 1 and 5 where dynfly is absent;
    a bf16 inference setting is not carried into the file (float32 weights)."""
    layer = MotionLayer.from_checkpoint(dit_ckpt)
    layer.head.inference_dtype = "bfloat16"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        out = export_mod.export(layer, tmp_path / "m.pt2", steps=3)
    assert [str(w.message)[:80] for w in caught if w.category is not DeprecationWarning] == []
    layer.head.inference_dtype = "float32"
    batches = {batch: _inputs(batch) for batch in (1, 5)}
    got = _outputs_without_dynfly(f"torch.export.load({str(out)!r}).module()", batches, tmp_path)
    for batch, (context, target, noise) in batches.items():
        expected = layer.generate(context, target, steps=3, noise=noise).numpy()
        np.testing.assert_allclose(got[batch], expected, atol=1e-5, rtol=1e-4)
    extra = {"dynfly.json": ""}
    torch.export.load(out, extra_files=extra)
    meta = json.loads(extra["dynfly.json"])
    assert meta["steps"] == 3 and meta["dtype"] == "float32" and meta["inputs"]["context"] == ["B", 16]


def test_onnx_matches_eager(dit_ckpt, tmp_path):
    ort = pytest.importorskip("onnxruntime")
    layer = MotionLayer.from_checkpoint(dit_ckpt)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        path = export_mod.export(layer, tmp_path / "m.onnx", format="onnx", steps=4, opset=17)
    # the tracer's notes on batch-independent shape checks and on the exporter chosen are not the user's concern
    # (torch's own use of its deprecated helpers, a DeprecationWarning hidden by default, may remain)
    shown = [w for w in caught if w.category is not DeprecationWarning or "legacy" in str(w.message)]
    assert [str(w.message)[:80] for w in shown] == []
    context, target, noise = _inputs(3)
    expected = layer.generate(context, target, steps=4, noise=noise).numpy()
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["context", "target", "noise"]
    (got,) = session.run(None, {"context": context.numpy(), "target": target.numpy(), "noise": noise.numpy()})
    np.testing.assert_allclose(got, expected, atol=1e-4, rtol=1e-4)


def test_deterministic_head_exports_without_noise(tmp_path):
    path, _ = make_checkpoint(tmp_path / "mlp.ckpt", [*DATA, "front_end=oracle", "head=mlp", "loss=no_dyn"])
    layer = MotionLayer.from_checkpoint(path)
    context, target, _ = _inputs(4)
    expected = layer.generate(context, target)
    program = torch.export.load(export_mod.export(layer, tmp_path / "mlp.pt2")).module()  # the default format
    torch.testing.assert_close(program(context, target), expected)
    traced = torch.jit.load(str(export_mod.export(layer, tmp_path / "mlp.pt", format="torchscript")))
    torch.testing.assert_close(traced(context, target), expected)


def test_bad_export_arguments(dit_ckpt, tmp_path):
    layer = MotionLayer.from_checkpoint(dit_ckpt)
    with pytest.raises(ValueError, match="format='tflite'"):
        export_mod.export(layer, tmp_path / "x", format="tflite")
    with pytest.raises(ValueError, match="opset >= 17"):
        export_mod.export(layer, tmp_path / "x", format="onnx", opset=13)
    with pytest.raises(SystemExit) as stop:
        export_mod.main([f"ckpt_path={dit_ckpt}", "out=x", "fromat=onnx"])
    assert stop.value.code == (
        "dynfly.export: error: fromat: not an argument of dynfly.export; known: ckpt_path, out, format, steps, "
        "tokens, opset"
    )


def test_export_leaves_the_callers_layer_as_it_was(dit_ckpt, tmp_path):
    """export() moved the caller's MotionLayer to the CPU and into eval mode in place."""
    layer = MotionLayer.from_checkpoint(dit_ckpt)
    layer.head.train()
    grads = [p.requires_grad for p in layer.head.parameters()]
    export_mod.export(layer, tmp_path / "m.pt2", steps=2)
    assert layer.head.training and [p.requires_grad for p in layer.head.parameters()] == grads


def test_a_plugin_flow_heads_noise_is_an_input_of_its_file():
    """A sampler head (``steps``) without the Spline-DiT's class: its n_ctrl gives the noise input's shape, and
    one with neither n_ctrl nor noise_shape is refused (its program would draw noise inside)."""
    from dynfly.errors import ConfigError

    class FlowHead(torch.nn.Module):
        steps, n_ctrl, horizon = 4, 6, 7

    assert export_mod.noise_shape(FlowHead()) == (6, 3)
    FlowHead.noise_shape = (5, 2)
    assert export_mod.noise_shape(FlowHead()) == (5, 2)
    del FlowHead.noise_shape
    FlowHead.n_ctrl = None
    with pytest.raises(
        ConfigError, match=r"the FlowHead has a sampler \(steps\) but declares no noise_shape"
    ):
        export_mod.noise_shape(FlowHead())


def test_a_token_front_ends_checkpoint_exports_with_its_token_count(tmp_path):
    """Without tokens=, the file's context is the checkpoint's front-end's [B, M, D] (here M = 4, D = 16): it
    matches eager generation on tokens, at another batch size."""
    path, _ = make_checkpoint(
        tmp_path / "tokens.ckpt",
        [*DATA, "front_end=longfly", "front_end.context_tokens=true", "head=spline_dit", "loss=dyn"],
    )
    out = export_mod.main([f"ckpt_path={path}", f"out={tmp_path / 'm.pt2'}", "steps=2"])
    layer = MotionLayer.from_checkpoint(path)
    g = torch.Generator().manual_seed(5)
    context, target, noise = (
        torch.randn(3, 4, 16, generator=g),
        torch.randn(3, 3, generator=g),
        torch.randn(3, 8, 3, generator=g),
    )
    extra = {"dynfly.json": ""}
    program = torch.export.load(out, extra_files=extra).module()
    torch.testing.assert_close(
        program(context, target, noise),
        layer.generate(context, target, steps=2, noise=noise),
        atol=1e-5,
        rtol=1e-4,
    )
    assert json.loads(extra["dynfly.json"])["inputs"]["context"] == ["B", 4, 16]


def test_a_default_export_records_the_heads_steps(dit_ckpt, tmp_path):
    """Exported without ``steps``, the side file recorded ``steps: null`` although the program bakes in the
    head's own sampler steps (10 for the Spline-DiT)."""
    layer = MotionLayer.from_checkpoint(dit_ckpt)
    assert layer.head.steps == 10
    out = export_mod.export(layer, tmp_path / "m.pt", format="torchscript")
    extra = {"dynfly.json": ""}
    program = torch.jit.load(str(out), _extra_files=extra)
    assert json.loads(extra["dynfly.json"])["steps"] == 10
    context, target, noise = _inputs(2)
    expected = layer.generate(context, target, steps=10, noise=noise)
    torch.testing.assert_close(program(context, target, noise), expected, atol=1e-5, rtol=1e-4)
