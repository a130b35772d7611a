"""Throw-away plugins for the plugin tests: a working head, broken variants, and an installed-package plugin."""

from __future__ import annotations

import sys
import textwrap
import uuid
from pathlib import Path

#: a minimal head that keeps the contract: a linear map of [pooled context, target] to the T waypoints.
GOOD_HEAD = """
import torch
from dynfly.heads.base import TrajectoryHead, head_inputs
from dynfly.motion.losses import DynamicAwareLoss


class ToyHead(TrajectoryHead):
    def __init__(self, context_dim, horizon, dyn_loss=None, hidden_dim=8, out_steps=None):
        super().__init__()
        self.horizon, self.context_dim = horizon, context_dim
        self.out_steps = horizon if out_steps is None else out_steps
        self.dyn_loss = dyn_loss if dyn_loss is not None else DynamicAwareLoss()
        self.lin = torch.nn.Linear(context_dim + 3, self.out_steps * 3)

    def _forward(self, intent):
        context, target = head_inputs(intent, self.context_dim)
        return self.lin(torch.cat([context, target], dim=-1)).reshape(-1, self.out_steps, 3)

    def loss(self, intent, expert):
        return self.dyn_loss.compute(self._forward(intent), expert, intent.target)

    def generate(self, intent, *, steps=None, noise=None):
        return self._forward(intent)
"""


def unique(prefix: str) -> str:
    """A module name no other test uses (``sys.modules`` outlives a test's tmp_path)."""
    return f"{prefix}_{uuid.uuid4().hex[:8]}"


def head_yaml(target: str, **extra: object) -> str:
    """A head option in dynfly's style (interpolating horizon, context_dim and hidden_dim)."""
    lines = [
        f"_target_: {target}",
        "horizon: ${horizon}",
        "context_dim: ${front_end.context_dim}",
        "hidden_dim: ${size.hidden_dim}",
    ]
    lines += [f"{key}: {value}" for key, value in extra.items()]
    return "\n".join(lines) + "\n"


def write_plugin(
    root: Path,
    folder: str,
    module: str,
    code: str,
    configs: dict[str, str],
    package: bool = False,
) -> Path:
    """``root/folder`` with the module (``module.py``, or ``__init__.py`` when ``package``) and ``configs``
    (``{"head/name.yaml": text}`` under ``conf/``). Returns the plugin folder."""
    plugin = root / folder
    plugin.mkdir(parents=True)
    code_file = plugin / "__init__.py" if package else plugin / f"{module}.py"
    code_file.write_text(textwrap.dedent(code))
    for rel, text in configs.items():
        file = plugin / "conf" / rel
        file.parent.mkdir(parents=True, exist_ok=True)
        file.write_text(text)
    return plugin


def write_toy_plugin(
    root: Path, configs: dict[str, str] | None = None, code: str = GOOD_HEAD
) -> tuple[Path, str]:
    """``root/toy``: ``code`` (``ToyHead`` by default) in a module of a name no other test uses, the option
    ``head=toy`` instantiating ``<module>.ToyHead``, and ``configs`` beside it. Returns the folder and the module."""
    module = unique("toy_head")
    toy = {"head/toy.yaml": head_yaml(f"{module}.ToyHead"), **(configs or {})}
    return write_plugin(root, "toy", module, code, toy), module


def write_installed_plugin(site: Path, dist: str, entry_name: str, package: str, option: str) -> Path:
    """A distribution installed into ``site`` (a folder to put on ``sys.path``): ``package/`` with a ToyHead and
    ``conf/head/<option>.yaml``, and ``<dist>-0.1.dist-info`` declaring ``[dynfly.plugins] entry_name = package``."""
    pkg = site / package
    (pkg / "conf" / "head").mkdir(parents=True)
    (pkg / "__init__.py").write_text(GOOD_HEAD)
    (pkg / "conf" / "head" / f"{option}.yaml").write_text(head_yaml(f"{package}.ToyHead"))
    info = site / f"{dist}-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[dynfly.plugins]\n{entry_name} = {package}\n")
    return pkg


def forget_modules(prefixes: tuple[str, ...]) -> None:
    """Drop test modules from ``sys.modules`` so that later tests import fresh copies."""
    for name in [n for n in sys.modules if n.split(".")[0].startswith(prefixes)]:
        del sys.modules[name]
