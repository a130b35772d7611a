"""Broken plugins give one clear PluginError naming the plugin, the file and the problem."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from plugin_fixtures import GOOD_HEAD, head_yaml, unique, write_plugin, write_toy_plugin

from dynfly.heads import MLPHead
from dynfly.motion.losses import DynamicAwareLoss
from dynfly.plugins import (
    PluginError,
    activate,
    check_head,
    discover,
    instantiate_head,
    origin_of,
    resolve_target,
)


def install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, code: str, **yaml_extra: object
) -> tuple[str, Path]:
    """A plugin folder ``broken`` on DYNFLY_PLUGIN_PATH with ``code`` as module; returns (module, plugin folder)."""
    module = unique("plug")
    target = yaml_extra.pop("target", f"{module}.ToyHead")
    plugin = write_plugin(
        tmp_path / "root", "broken", module, code, {"head/broken.yaml": head_yaml(target, **yaml_extra)}
    )
    monkeypatch.setenv("DYNFLY_PLUGIN_PATH", str(tmp_path / "root"))
    activate(discover().usable)
    return module, plugin


def head_cfg(plugin: Path) -> object:
    cfg = OmegaConf.create({"horizon": 7, "front_end": {"context_dim": 8}, "size": {"hidden_dim": 16}})
    cfg.head = OmegaConf.load(plugin / "conf" / "head" / "broken.yaml")
    return cfg.head


def build(plugin: Path) -> torch.nn.Module:
    return instantiate_head(
        head_cfg(plugin), dyn_loss=DynamicAwareLoss(), context_dim=8, horizon=7, option="broken"
    )


def test_import_error_names_plugin_file_line_and_cause(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    module, plugin = install(tmp_path, monkeypatch, "import torch\nimport no_such_dependency_xyz\n")
    with pytest.raises(PluginError) as info:
        build(plugin)
    message = str(info.value)
    assert message.startswith(
        f"plugin 'broken' (DYNFLY_PLUGIN_PATH: {plugin}), file {plugin / (module + '.py')}"
    )
    assert f"config head=broken ({plugin / 'conf' / 'head' / 'broken.yaml'})" in message
    assert (
        f"importing module {module!r} failed: ModuleNotFoundError: No module named 'no_such_dependency_xyz'"
        in message
    )
    assert message.endswith(f"(at {plugin / (module + '.py')}, line 2)")


def test_syntax_error_names_the_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    module, plugin = install(tmp_path, monkeypatch, "x = 1\ndef broken(:\n")
    with pytest.raises(PluginError, match=rf"SyntaxError: .* \(at {plugin / (module + '.py')}, line 2\)$"):
        build(plugin)


def test_unresolvable_target_names_the_yaml(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    module, plugin = install(tmp_path, monkeypatch, GOOD_HEAD, target="PLACEHOLDER")
    (plugin / "conf" / "head" / "broken.yaml").write_text(head_yaml(f"{module}.ToyHeed"))
    with pytest.raises(PluginError) as info:
        build(plugin)
    message = str(info.value)
    assert f"config head=broken ({plugin / 'conf' / 'head' / 'broken.yaml'})" in message
    assert f"_target_ '{module}.ToyHeed' cannot be resolved: {module!r}" in message
    assert message.endswith("has no attribute 'ToyHeed'")


def test_missing_module_is_reported_as_not_on_the_import_path() -> None:
    with pytest.raises(
        PluginError, match=r"^module 'nowhere_xyz' \(not on the import path\): .*no module 'nowhere_xyz'"
    ):
        resolve_target("nowhere_xyz.Head")
    with pytest.raises(PluginError, match="is not a dotted Python path"):
        resolve_target("not a path")


def test_constructor_error_is_wrapped(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _, plugin = install(tmp_path, monkeypatch, GOOD_HEAD, no_such_argument=3)
    with pytest.raises(PluginError, match=r"constructing .*ToyHead failed: TypeError: .*no_such_argument"):
        build(plugin)


def test_wrong_output_shape_is_reported(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _, plugin = install(tmp_path, monkeypatch, GOOD_HEAD, out_steps=5)
    with pytest.raises(PluginError) as info:
        build(plugin)
    message = str(info.value)
    assert "plugin 'broken'" in message and "broken.yaml" in message
    assert "ToyHead.generate(Intent(context [2, 8], target [2, 3])) returned shape (2, 5, 3)" in message
    assert "[B, T, 3] = (2, 7, 3) with T = horizon = 7" in message


NOT_A_HEAD = """
import torch
class ToyHead(torch.nn.Module):
    def __init__(self, context_dim, horizon, dyn_loss=None, hidden_dim=8):
        super().__init__()
        self.horizon = horizon
"""

NO_LOSS = GOOD_HEAD.replace("    def loss(self, intent, expert):", "    def _unused(self, intent, expert):")

NO_LOSS_KEY = GOOD_HEAD.replace(
    "return self.dyn_loss.compute(self._forward(intent), expert, intent.target)",
    "return {'pos': (self._forward(intent) - expert).abs().mean()}",
)

NO_GRAD = GOOD_HEAD.replace(
    "return self.dyn_loss.compute(self._forward(intent), expert, intent.target)",
    "return {'loss': (self._forward(intent) - expert).abs().mean().detach()}",
)

RAISES = GOOD_HEAD.replace("return self._forward(intent)", "raise RuntimeError('boom')")


@pytest.mark.parametrize(
    ("code", "expected"),
    [
        (NOT_A_HEAD, "ToyHead is not a dynfly.heads.base.TrajectoryHead subclass"),
        (NO_LOSS, "ToyHead does not implement loss() of the TrajectoryHead contract"),
        (
            NO_LOSS_KEY,
            "ToyHead.loss(intent, expert) must return a dict with the key 'loss' (the optimised sum); got ['pos']",
        ),
        (NO_GRAD, "ToyHead.loss(intent, expert)['loss'] carries no gradient"),
        (RAISES, "ToyHead.generate(Intent(context [2, 8], target [2, 3])) raised RuntimeError: boom (at"),
    ],
)
def test_contract_breaks_are_named(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, code: str, expected: str
) -> None:
    _, plugin = install(tmp_path, monkeypatch, code)
    with pytest.raises(PluginError) as info:
        build(plugin)
    assert str(info.value).startswith(f"plugin 'broken' (DYNFLY_PLUGIN_PATH: {plugin})")
    assert expected in str(info.value)


def test_horizon_mismatch_is_named() -> None:
    head = MLPHead(context_dim=8, horizon=5, hidden_dim=16)
    with pytest.raises(PluginError, match=r"^here: MLPHead.horizon = 5, expected 7"):
        check_head(head, context_dim=8, horizon=7, origin="here")


def test_check_leaves_rng_buffers_and_mode_as_they_were() -> None:
    head = MLPHead(context_dim=8, horizon=7, hidden_dim=16)
    head.register_buffer("stat", torch.zeros(3))
    loss = head.loss

    def loss_that_updates_a_buffer(intent, expert):  # like a BatchNorm's running statistics in training mode
        head.stat.add_(1.0)
        return loss(intent, expert)

    head.loss = loss_that_updates_a_buffer
    head.eval()
    torch.manual_seed(123)
    state = torch.random.get_rng_state()
    check_head(head, context_dim=8, horizon=7, origin="built-in", tokens=4)
    assert torch.equal(torch.random.get_rng_state(), state)
    assert not head.training and torch.equal(head.stat, torch.zeros(3))
    assert all(p.grad is None for p in head.parameters())


def test_origin_of_tells_built_in_plugin_and_other_code(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    module, plugin = install(tmp_path, monkeypatch, GOOD_HEAD)
    assert origin_of(f"{module}.ToyHead") == (
        f"plugin 'broken' (DYNFLY_PLUGIN_PATH: {plugin}), file {plugin / (module + '.py')}"
    )
    assert origin_of("dynfly.heads.MLPHead") == "built-in"
    assert origin_of("json.JSONDecoder").startswith("module 'json', file ")
    assert module not in __import__("sys").modules  # origin_of only locates, it imports nothing


class _NoForward(torch.nn.Module):
    context_dim = 8


def _front_ends():
    from dynfly.front_ends.base import FrontEnd

    class NoForward(FrontEnd):
        context_dim = 8

    class ZeroWidth(FrontEnd):
        context_dim = 0

        def forward(self, batch):  # pragma: no cover - never called
            raise AssertionError

    class Good(FrontEnd):
        context_dim = 8

        def forward(self, batch):  # pragma: no cover - never called
            raise AssertionError

    return NoForward(), ZeroWidth(), Good()


def test_the_front_end_contract_names_what_a_plugin_front_end_lacks() -> None:
    from dynfly.plugins.validation import check_front_end

    no_forward, zero_width, good = _front_ends()
    with pytest.raises(
        PluginError, match=r"^origin: _NoForward is not a dynfly\.front_ends\.base\.FrontEnd subclass"
    ):
        check_front_end(_NoForward(), "origin")
    with pytest.raises(PluginError, match=r"NoForward does not implement forward\(batch\) -> Intent"):
        check_front_end(no_forward, "origin")
    with pytest.raises(PluginError, match=r"ZeroWidth\.context_dim = 0; expected a positive int"):
        check_front_end(zero_width, "origin")
    check_front_end(good, "origin")  # passes


REPO_ROOT = Path(__file__).resolve().parents[2]
#: a plugin head whose constructor raises
REFUSES = GOOD_HEAD.replace(
    "        super().__init__()\n",
    "        super().__init__()\n        raise ValueError('toy head refuses')\n",
)


def test_train_reports_a_plugin_head_that_cannot_be_built_in_one_line(tmp_path: Path) -> None:
    """PluginError dropped from cli_errors.user_errors(): a plugin head whose constructor raises ended
    ``dynfly.train`` in a traceback instead of the one ``dynfly.train: error:`` line naming the plugin."""
    plugin, module = write_toy_plugin(tmp_path / "root", code=REFUSES)
    env = {**os.environ, "DYNFLY_PLUGIN_PATH": str(tmp_path / "root")}
    env.pop("HYDRA_FULL_ERROR", None)
    run_dir = tmp_path / "run"
    done = subprocess.run(
        [sys.executable, "-m", "dynfly.train", "head=toy", "debug=fast", f"hydra.run.dir={run_dir}"],
        cwd=REPO_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 1, done.stderr[-3000:]
    assert "Traceback" not in done.stdout + done.stderr
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith(f"dynfly.train: error: plugin 'toy' (DYNFLY_PLUGIN_PATH: {plugin}), file ")
    assert f"config head=toy ({plugin / 'conf' / 'head' / 'toy.yaml'})" in line
    raise_line = REFUSES.splitlines().index("        raise ValueError('toy head refuses')") + 1
    assert line.endswith(
        f"constructing {module}.ToyHead failed: ValueError: toy head refuses "
        f"(at {plugin / (module + '.py')}, line {raise_line})"
    )
    assert (
        f"[dynfly.train][ERROR] - {line.removeprefix('dynfly.train: error: ')}"
        in (run_dir / "train.log").read_text()
    )
    assert not (run_dir / "metrics.json").exists()
