"""The Hydra hook: plugins become selectable options of dynfly's apps (and only of dynfly's apps)."""

from __future__ import annotations

import importlib.machinery
import json
import subprocess
import sys
import textwrap
import types
import warnings
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.config_search_path import SearchPathElement
from hydra.core.global_hydra import GlobalHydra
from hydra.utils import instantiate
from plugin_fixtures import (
    GOOD_HEAD,
    head_yaml,
    unique,
    write_installed_plugin,
    write_plugin,
    write_toy_plugin,
)

from dynfly.plugins import PluginWarning, instantiate_head
from dynfly.plugins.search_path import PROVIDER_PREFIX
from helpers import composed
from hydra_plugins.dynfly_searchpath import belongs_to_dynfly

REPO_ROOT = Path(__file__).resolve().parents[2]


def fake_dynfly_conf(tmp_path: Path) -> Path:
    """A miniature dynfly config tree (``.../dynfly/conf``): train.yaml with a head group holding ``mlp``."""
    conf = tmp_path / "fake" / "dynfly" / "conf"
    (conf / "head").mkdir(parents=True)
    (conf / "train.yaml").write_text(
        textwrap.dedent(
            """\
            defaults:
              - head: mlp
              - _self_
            horizon: 7
            size: {hidden_dim: 16}
            front_end: {context_dim: 8}
            loss: {_target_: dynfly.motion.losses.DynamicAwareLoss}
            """
        )
    )
    (conf / "head" / "mlp.yaml").write_text(head_yaml("dynfly.heads.MLPHead"))
    return conf


def plugin_entries() -> list[SearchPathElement]:
    path = GlobalHydra.instance().config_loader().get_search_path().get_path()
    return [e for e in path if e.provider.startswith(PROVIDER_PREFIX)]


class FakeSearchPath:
    def __init__(self, *paths: str) -> None:
        self.elements = [SearchPathElement("main", p) for p in paths]

    def get_path(self) -> list[SearchPathElement]:
        return self.elements


def test_env_path_plugin_is_selectable_and_instantiates(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    plugin, module = write_toy_plugin(tmp_path / "root")
    monkeypatch.setenv("DYNFLY_PLUGIN_PATH", str(tmp_path / "root"))
    with initialize_config_dir(version_base="1.3", config_dir=str(fake_dynfly_conf(tmp_path))):
        cfg = compose("train", overrides=["head=toy"])
        assert [e.path for e in plugin_entries()] == [f"dynfly-file://{(plugin / 'conf').resolve()}"]
    assert cfg.head._target_ == f"{module}.ToyHead" and cfg.head.context_dim == 8 and cfg.head.horizon == 7
    head = instantiate_head(cfg.head, dyn_loss=instantiate(cfg.loss), context_dim=8, horizon=7, option="toy")
    assert type(head).__module__ == module
    assert head.lin.in_features == 8 + 3 and head.lin.out_features == 7 * 3
    assert head.dyn_loss.vel == 0.2


def test_built_in_options_keep_working_beside_plugins(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    write_toy_plugin(tmp_path / "root", code="raise ImportError('broken on purpose')")
    monkeypatch.setenv("DYNFLY_PLUGIN_PATH", str(tmp_path / "root"))
    with initialize_config_dir(version_base="1.3", config_dir=str(fake_dynfly_conf(tmp_path))):
        cfg = compose("train")
    head = instantiate_head(cfg.head, dyn_loss=instantiate(cfg.loss), context_dim=8, horizon=7, option="mlp")
    assert type(head).__name__ == "MLPHead"


def test_entry_point_plugin_is_selectable(tmp_path: Path) -> None:
    package = unique("ep_pkg")
    write_installed_plugin(tmp_path / "site", "dynfly-ep-toy", "ep_toy", package, "ep_head")
    sys.path.insert(0, str(tmp_path / "site"))
    with initialize_config_dir(version_base="1.3", config_dir=str(fake_dynfly_conf(tmp_path))):
        cfg = compose("train", overrides=["head=ep_head"])
        assert [e.provider for e in plugin_entries()] == [f"{PROVIDER_PREFIX}:ep_toy"]
    head = instantiate_head(cfg.head, dyn_loss=instantiate(cfg.loss), context_dim=8, horizon=7)
    assert type(head).__module__ == package


def test_plugin_experiment_group_is_reachable(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    experiment = "# @package _global_\ndefaults:\n  - override /head: toy\nhorizon: 5\n"
    _, module = write_toy_plugin(tmp_path / "root", {"experiment/toy_exp.yaml": experiment})
    monkeypatch.setenv("DYNFLY_PLUGIN_PATH", str(tmp_path / "root"))
    with initialize_config_dir(version_base="1.3", config_dir=str(fake_dynfly_conf(tmp_path))):
        cfg = compose("train", overrides=["+experiment=toy_exp"])
    assert cfg.head._target_ == f"{module}.ToyHead" and cfg.head.horizon == 5


def test_another_hydra_app_is_unaffected(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    write_toy_plugin(tmp_path / "root")
    monkeypatch.setenv("DYNFLY_PLUGIN_PATH", str(tmp_path / "root"))
    other = tmp_path / "other_app" / "conf"
    other.mkdir(parents=True)
    (other / "config.yaml").write_text("name: other\n")
    path_before = list(sys.path)
    with initialize_config_dir(version_base="1.3", config_dir=str(other)):
        assert compose("config").name == "other"
        assert plugin_entries() == []
        search_path = GlobalHydra.instance().config_loader().get_search_path().get_path()
        assert not any(e.path.startswith("dynfly-file://") for e in search_path)  # read by Hydra's own source
        # no `head` group exists in this app: `+head=toy` stays a plain string value
        assert compose("config", overrides=["+head=toy"]).head == "toy"
    assert sys.path == path_before


@pytest.mark.parametrize(
    ("paths", "expected"),
    [
        (("pkg://hydra.conf", "pkg://dynfly.conf"), True),
        (("pkg://hydra.conf", "file:///somewhere/src/dynfly/conf"), True),
        (("pkg://hydra.conf", f"file://{REPO_ROOT / 'conf'}"), True),  # dynfly's conf under its real name
        (("pkg://hydra.conf", f"file://{REPO_ROOT / 'sweeps'}"), True),  # the sweeps folder beside it
        (("pkg://hydra.conf", "file:///somewhere/else/conf"), False),
        (("pkg://hydra.conf", "pkg://otherapp.conf"), False),
        (("pkg://hydra.conf",), False),
    ],
)
def test_only_dynfly_search_paths_are_extended(paths: tuple[str, ...], expected: bool) -> None:
    assert belongs_to_dynfly(FakeSearchPath(*paths)) is expected


@pytest.mark.parametrize(
    ("main_name", "argv0", "expected"),
    [
        ("dynfly.train", "/x/train.py", True),  # python -m dynfly.train -cd sweeps -cn NAME
        (None, "/venv/bin/dynfly-train", True),  # the console script
        ("pytest", "/venv/bin/pytest", False),
    ],
)
def test_dynfly_entry_points_count_as_dynfly_apps(
    monkeypatch: pytest.MonkeyPatch, main_name: str | None, argv0: str, expected: bool
) -> None:
    main = types.ModuleType("__main__")
    main.__spec__ = importlib.machinery.ModuleSpec(main_name, None) if main_name else None
    monkeypatch.setitem(sys.modules, "__main__", main)
    monkeypatch.setattr(sys, "argv", [argv0])
    assert belongs_to_dynfly(FakeSearchPath("pkg://hydra.conf", "file:///elsewhere/sweeps")) is expected


def test_a_skipped_plugin_is_warned_about_once(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "root" / "noconf").mkdir(parents=True)
    monkeypatch.setenv("DYNFLY_PLUGIN_PATH", str(tmp_path / "root"))
    conf = fake_dynfly_conf(tmp_path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(2):
            with initialize_config_dir(version_base="1.3", config_dir=str(conf)):
                compose("train")
            GlobalHydra.instance().clear()
    messages = [str(w.message) for w in caught if issubclass(w.category, PluginWarning)]
    assert len(messages) == 1 and "plugin 'noconf'" in messages[0] and "no conf/ folder" in messages[0]


def _fresh_python(code: str, cwd: Path, env_path: str) -> dict:
    env = {"PATH": "/usr/bin:/bin", "DYNFLY_PLUGIN_PATH": env_path, "PYTHONPATH": str(REPO_ROOT / "src")}
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


PROBE = """
import json, sys
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
path_before = list(sys.path)
with initialize_config_dir(version_base="1.3", config_dir={conf!r}):
    cfg = compose({name!r}, overrides={overrides!r})
    providers = [e.provider for e in GlobalHydra.instance().config_loader().get_search_path().get_path()]
print(json.dumps({{"torch": "torch" in sys.modules, "dynfly_plugins": "dynfly.plugins" in sys.modules,
                  "path_added": [p for p in sys.path if p not in path_before], "providers": providers}}))
"""


def test_hook_is_cheap_and_inert_for_other_apps_in_a_fresh_process(tmp_path: Path) -> None:
    write_toy_plugin(tmp_path / "root")
    other = tmp_path / "other_app"
    other.mkdir()
    (other / "config.yaml").write_text("name: other\n")
    inert = _fresh_python(
        PROBE.format(conf=str(other), name="config", overrides=[]), tmp_path, str(tmp_path / "root")
    )
    assert inert == {
        "torch": False,
        "dynfly_plugins": False,
        "path_added": [],
        "providers": ["hydra", "main", "schema"],
    }
    active = _fresh_python(
        PROBE.format(conf=str(fake_dynfly_conf(tmp_path)), name="train", overrides=["head=toy"]),
        tmp_path,
        str(tmp_path / "root"),
    )
    assert active["torch"] is False and active["dynfly_plugins"] is True
    assert active["path_added"] == [str((tmp_path / "root" / "toy").resolve())]
    assert f"{PROVIDER_PREFIX}:toy" in active["providers"]


def test_a_plugin_option_named_like_a_built_in_one_loses_to_it_and_is_warned_about(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``search_path.append`` -> ``prepend``: a plugin's head/mlp.yaml came before dynfly's own conf and silently
    replaced the built-in ``head=mlp`` of every run."""
    module = unique("clash")
    root = tmp_path / "root"
    plugin = write_plugin(root, "clash", module, GOOD_HEAD, {"head/mlp.yaml": head_yaml(f"{module}.ToyHead")})
    monkeypatch.setenv("DYNFLY_PLUGIN_PATH", str(root))
    with (
        pytest.warns(PluginWarning, match="head option 'mlp' is provided 2 times") as caught,
        composed(["head=mlp"]) as cfg,
    ):
        providers = [e.provider for e in GlobalHydra.instance().config_loader().get_search_path().get_path()]
    assert cfg.head._target_ == "dynfly.heads.MLPHead" and cfg.head.layers == 2  # conf/head/mlp.yaml's
    assert providers.index(f"{PROVIDER_PREFIX}:clash") > providers.index("main")
    (message,) = [str(w.message) for w in caught if "head option 'mlp'" in str(w.message)]
    assert "built-in (" in message and message.index("built-in (") < message.index("plugin 'clash'")
    assert f"plugin 'clash' (DYNFLY_PLUGIN_PATH: {plugin / 'conf' / 'head' / 'mlp.yaml'})" in message
