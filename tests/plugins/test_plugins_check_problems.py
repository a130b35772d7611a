"""``python -m dynfly.plugins --check`` fails on a plugin yaml that does not parse (naming file:line), on a plugin
that provides no selectable option, and on a DYNFLY_PLUGIN_PATH entry that is a plugin folder itself; the
build-time check of a plugin head also runs a token context ``[B, M, D]``."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
from omegaconf import OmegaConf
from plugin_fixtures import GOOD_HEAD, head_yaml, unique, write_plugin

from dynfly.motion.losses import DynamicAwareLoss
from dynfly.plugins import PluginError, activate, discover, instantiate_head
from dynfly.plugins.__main__ import main
from dynfly.plugins.search_path import report_problems

BROKEN_YAML = "_target_: {target}\nhorizon: ${{horizon}}\n  context_dim: [1, 2\n"


def problems_of_check(capsys: pytest.CaptureFixture) -> list[str]:
    """Run ``--check``, assert it fails, and return its problem lines (without the ``problem:`` prefix)."""
    assert main(["--check"]) == 1
    out = capsys.readouterr().out
    assert "check passed" not in out
    return [line.split("problem: ", 1)[1] for line in out.splitlines() if line.startswith("problem: ")]


@pytest.fixture(autouse=True)
def wide(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("COLUMNS", "400")


def test_a_yaml_syntax_error_fails_the_check_with_file_and_line(capsys: pytest.CaptureFixture) -> None:
    module = unique("yamlbad")
    plugin = write_plugin(
        Path.cwd() / "plugins",
        "yamlbad",
        module,
        GOOD_HEAD,
        {
            "head/yamlbad.yaml": BROKEN_YAML.format(target=f"{module}.ToyHead"),
            "experiment/fine.yaml": "# @package _global_\nhead: {n_ctrl: 3}\n",
        },
    )
    file = plugin / "conf" / "head" / "yamlbad.yaml"
    assert problems_of_check(capsys) == [
        f"plugin 'yamlbad' (plugins folder: {plugin}): {file}:3:14: YAML syntax error: mapping values are not "
        "allowed here"
    ]
    with warnings.catch_warnings(record=True) as caught:  # dynfly's apps warn about it at start-up too
        warnings.simplefilter("always")
        report_problems(discover())
    assert any(f"{file}:3:14: YAML syntax error" in str(w.message) for w in caught)


def test_an_unterminated_flow_sequence_is_named_too(capsys: pytest.CaptureFixture) -> None:
    module = unique("yamlflow")
    plugin = write_plugin(
        Path.cwd() / "plugins",
        "yamlflow",
        module,
        GOOD_HEAD,
        {"front_end/f.yaml": f"_target_: {module}.ToyHead\ncontext_dim: [1, 2\nother: 3\n"},
    )
    (message,) = problems_of_check(capsys)
    assert message.startswith(
        f"plugin 'yamlflow' (plugins folder: {plugin}): {plugin / 'conf/front_end/f.yaml'}:"
    )
    assert "YAML syntax error: " in message


def test_a_plugin_whose_yaml_lies_directly_under_conf_provides_nothing(capsys: pytest.CaptureFixture) -> None:
    module = unique("loose")
    plugin = write_plugin(
        Path.cwd() / "plugins", "loose", module, GOOD_HEAD, {"loose.yaml": head_yaml(f"{module}.ToyHead")}
    )
    assert problems_of_check(capsys) == [
        f"plugin 'loose' (plugins folder: {plugin}) provides no config option: no conf/<group>/<option>.yaml "
        f"in {plugin / 'conf'}; loose.yaml is directly under conf/, where no group selects it: move each into "
        "its group's folder, e.g. conf/head/loose.yaml for head=loose"
    ]


def test_a_plugin_option_shadowed_in_an_unlisted_group_fails_the_check(capsys: pytest.CaptureFixture) -> None:
    """--check compared the head and front_end options alone: a plugin's experiment/base_dyn.yaml, which the
    built-in one shadows, passed."""
    module = unique("shadow")
    experiment = "# @package _global_\ndefaults:\n  - override /head: shadow\n"
    files = {"head/shadow.yaml": head_yaml(f"{module}.ToyHead"), "experiment/base_dyn.yaml": experiment}
    write_plugin(Path.cwd() / "plugins", "shadow", module, GOOD_HEAD, files)
    found = problems_of_check(capsys)
    assert len(found) == 1 and found[0].startswith(
        "experiment option 'base_dyn' is provided 2 times: built-in"
    )


def test_a_module_two_plugins_provide_or_an_installed_one_shadows_fails_the_check(
    capsys: pytest.CaptureFixture,
) -> None:
    """Only the first of two plugins' same-named modules is ever imported; a plugin module named like an installed
    one (``json``) is never imported at all (plugin folders are appended to sys.path)."""
    module = unique("dup_mod")
    first = write_plugin(
        Path.cwd() / "plugins", "one", module, GOOD_HEAD, {"head/one.yaml": head_yaml(f"{module}.ToyHead")}
    )
    second = write_plugin(
        Path.cwd() / "plugins", "two", module, GOOD_HEAD, {"head/two.yaml": head_yaml(f"{module}.ToyHead")}
    )
    write_plugin(
        Path.cwd() / "plugins", "jsonish", "json", GOOD_HEAD, {"head/jsonish.yaml": head_yaml("json.ToyHead")}
    )
    found = problems_of_check(capsys)
    assert any(
        f"module '{module}' is provided by several plugins (plugin 'one' (plugins folder: {first}), plugin 'two' "
        f"(plugins folder: {second})): only the first is imported" in line
        for line in found
    ), found
    assert any(
        line.startswith("plugin 'jsonish'") and "its module 'json' is shadowed by" in line for line in found
    )


def test_a_plugin_with_an_empty_conf_provides_nothing(capsys: pytest.CaptureFixture) -> None:
    plugin = write_plugin(Path.cwd() / "plugins", "empty", unique("empty"), GOOD_HEAD, {})
    (plugin / "conf").mkdir()
    assert problems_of_check(capsys) == [
        f"plugin 'empty' (plugins folder: {plugin}) provides no config option: no conf/<group>/<option>.yaml "
        f"in {plugin / 'conf'}"
    ]


def test_a_plugin_path_entry_that_is_a_plugin_names_its_parent(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture
) -> None:
    module = unique("itself")
    plugin = write_plugin(
        tmp_path / "root", "my_head", module, GOOD_HEAD, {"head/mine.yaml": head_yaml(f"{module}.ToyHead")}
    )
    monkeypatch.setenv("DYNFLY_PLUGIN_PATH", str(plugin))
    assert problems_of_check(capsys) == [
        f"DYNFLY_PLUGIN_PATH entry '{plugin}' is itself a plugin folder (it holds conf/ and Python code), not a "
        f"folder of plugin folders: list its parent '{tmp_path / 'root'}' instead"
    ]
    assert discover().plugins == []  # no 'conf' / 'tests' pseudo-plugins
    monkeypatch.setenv("DYNFLY_PLUGIN_PATH", str(tmp_path / "root"))
    assert main(["--check"]) == 0


TOKENS_FAIL = GOOD_HEAD.replace(
    "    def _forward(self, intent):\n",
    "    def _forward(self, intent):\n"
    "        if intent.context.dim() == 3:\n"
    "            raise ValueError('tokens are not supported')\n",
)

TOKENS_WRONG_SHAPE = GOOD_HEAD.replace(
    "context, target = head_inputs(intent, self.context_dim)",
    "context, target = intent.context.reshape(len(intent.target), -1)[:, : self.context_dim], intent.target\n"
    "        if intent.context.dim() == 3:\n"
    "            return self.lin(torch.cat([context, target], -1)).reshape(-1, self.out_steps, 3)[:, :-1]",
)


FIXED_BATCH = GOOD_HEAD.replace(".reshape(-1, self.out_steps, 3)", ".reshape(2, self.out_steps, 3)")


def build_plugin_head(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, code: str) -> Path:
    """Build the head of a plugin ``tok`` with ``code`` as its module (context_dim 8, horizon 7)."""
    module = unique("tok")
    plugin = write_plugin(
        tmp_path / "root", "tok", module, code, {"head/tok.yaml": head_yaml(f"{module}.ToyHead")}
    )
    monkeypatch.setenv("DYNFLY_PLUGIN_PATH", str(tmp_path / "root"))
    activate(discover().usable)
    cfg = OmegaConf.create({"horizon": 7, "front_end": {"context_dim": 8}, "size": {"hidden_dim": 16}})
    cfg.head = OmegaConf.load(plugin / "conf" / "head" / "tok.yaml")
    instantiate_head(cfg.head, dyn_loss=DynamicAwareLoss(), context_dim=8, horizon=7, option="tok")
    return plugin


@pytest.mark.parametrize(
    ("code", "expected"),
    [
        (
            TOKENS_FAIL,
            "ToyHead.generate(Intent(context [3, 3, 8], target [3, 3])) raised ValueError: tokens are not supported",
        ),
        (
            TOKENS_WRONG_SHAPE,
            "ToyHead.generate(Intent(context [3, 3, 8], target [3, 3])) returned shape (3, 6, 3); the contract is "
            "[B, T, 3] = (3, 7, 3)",
        ),
        (  # passes at B = 2, the only batch size checked before: it failed in training
            FIXED_BATCH,
            "ToyHead.generate(Intent(context [3, 3, 8], target [3, 3])) raised RuntimeError: shape '[2, 7, 3]' is "
            "invalid for input of size 63",
        ),
    ],
)
def test_a_head_failing_only_on_a_token_context_is_named(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, code: str, expected: str
) -> None:
    with pytest.raises(PluginError) as info:
        build_plugin_head(tmp_path, monkeypatch, code)
    message = str(info.value)
    assert message.startswith("plugin 'tok' (DYNFLY_PLUGIN_PATH: ") and "config head=tok (" in message
    assert expected in message


def test_a_head_that_pools_tokens_passes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    build_plugin_head(tmp_path, monkeypatch, GOOD_HEAD)
