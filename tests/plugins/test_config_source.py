"""dynfly's config source: files read as Hydra reads them, a YAML syntax error one line naming file, line, column."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra._internal.core_plugins.file_config_source import FileConfigSource
from hydra.core.config_search_path import SearchPathElement
from hydra.errors import ConfigCompositionException
from plugin_fixtures import write_toy_plugin
from test_plugins_search_path import fake_dynfly_conf

from hydra_plugins.dynfly_searchpath.config_source import (
    DynflyFileConfigSource,
    command_line_config_dir,
    read_files_through_dynfly,
)

REPO_ROOT = Path(__file__).resolve().parents[2]
#: a head option whose fourth line is not YAML (a mapping value inside a plain scalar, column 6)
BROKEN_HEAD = "_target_: dynfly.heads.MLPHead\nhorizon: ${horizon}\ncontext_dim: 8\nbad: x: [\n"


def test_a_valid_file_loads_as_hydras_own_source_loads_it(tmp_path: Path) -> None:
    (tmp_path / "head").mkdir()
    (tmp_path / "head" / "mlp.yaml").write_text("# @package _global_\nhidden_dim: 16\nlayers: [1, 2]\n")
    ours = DynflyFileConfigSource("main", f"dynfly-file://{tmp_path}").load_config("head/mlp")
    hydras = FileConfigSource("main", f"file://{tmp_path}").load_config("head/mlp")
    assert ours.config == hydras.config == {"hidden_dim": 16, "layers": [1, 2]}
    assert ours.header == hydras.header and ours.header["package"] == "_global_"
    assert ours.path == f"dynfly-file://{tmp_path}" and ours.provider == "main"


def test_a_yaml_syntax_error_is_one_line_naming_file_line_and_column(tmp_path: Path) -> None:
    (tmp_path / "head").mkdir()
    (tmp_path / "head" / "bad.yaml").write_text(BROKEN_HEAD)
    with pytest.raises(ConfigCompositionException) as caught:
        DynflyFileConfigSource("main", f"dynfly-file://{tmp_path}").load_config("head/bad.yaml")
    file = os.path.realpath(tmp_path / "head" / "bad.yaml")
    assert str(caught.value) == f"{file}:4:7: YAML syntax error: mapping values are not allowed here"


def test_file_entries_move_to_dynflys_scheme_and_others_stay() -> None:
    elements = [
        SearchPathElement("hydra", "pkg://hydra.conf"),
        SearchPathElement("main", "/opt/app/dynfly/conf"),  # how Hydra spells the primary folder
        SearchPathElement("dynfly-plugin:toy", "file:///opt/plugins/toy/conf"),
        SearchPathElement("schema", "structured://"),
    ]
    read_files_through_dynfly(elements)
    assert [e.path for e in elements] == [
        "pkg://hydra.conf",
        "dynfly-file:///opt/app/dynfly/conf",
        "dynfly-file:///opt/plugins/toy/conf",
        "structured://",
    ]


def test_composing_a_broken_plugin_option_names_its_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    plugin, module = write_toy_plugin(tmp_path / "root", {"head/broken.yaml": BROKEN_HEAD})
    monkeypatch.setenv("DYNFLY_PLUGIN_PATH", str(tmp_path / "root"))
    with (
        pytest.warns(UserWarning, match="broken.yaml:4:7: YAML syntax error"),  # the start-up warning
        initialize_config_dir(version_base="1.3", config_dir=str(fake_dynfly_conf(tmp_path))),
    ):
        assert compose("train", overrides=["head=toy"]).head._target_ == f"{module}.ToyHead"  # the rest works
        with pytest.raises(ConfigCompositionException, match=r"broken\.yaml:4:7: YAML syntax error: mapping"):
            compose("train", overrides=["head=broken"])
    assert (plugin / "conf" / "head" / "broken.yaml").read_text() == BROKEN_HEAD


def test_train_reports_a_broken_plugin_option_in_one_line(tmp_path: Path) -> None:
    write_toy_plugin(tmp_path / "root", {"head/broken.yaml": BROKEN_HEAD})
    env = {**os.environ, "DYNFLY_PLUGIN_PATH": str(tmp_path / "root")}
    env.pop("HYDRA_FULL_ERROR", None)
    done = subprocess.run(
        [sys.executable, "-m", "dynfly.train", "head=broken", f"hydra.run.dir={tmp_path / 'run'}"],
        cwd=REPO_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    file = os.path.realpath(tmp_path / "root" / "toy" / "conf" / "head" / "broken.yaml")
    assert done.returncode == 1
    assert "Traceback" not in done.stderr
    assert f"\n{file}:4:7: YAML syntax error: mapping values are not allowed here\n" in done.stderr
    assert not (tmp_path / "run").exists()  # stopped at composition, before any run folder


@pytest.mark.parametrize(
    "argv",
    [["-cd", "{dir}"], ["--config-dir", "{dir}"], ["--config-dir={dir}"], ["seed=1", "-cd", "{dir}", "-m"]],
)
def test_the_command_line_config_dir_is_read_as_hydra_reads_it(tmp_path: Path, argv: list[str]) -> None:
    argv = [a.format(dir=tmp_path) for a in argv]
    assert command_line_config_dir(argv) == str(tmp_path)


@pytest.mark.parametrize("argv", [[], ["seed=1", "-m"], ["-cd", "no/such/folder"], ["--cfg", "nonsense"]])
def test_no_usable_config_dir_adds_nothing(argv: list[str]) -> None:
    assert command_line_config_dir(argv) is None


def test_a_yaml_error_in_a_cd_folder_is_one_line(tmp_path: Path) -> None:
    """A sweep file given with -cd was read by Hydra's own file source, which printed PyYAML's traceback."""
    sweeps = tmp_path / "my_sweeps"
    sweeps.mkdir()
    (sweeps / "bad.yaml").write_text("defaults:\n  - train\n  - _self_\nseed: [1,\n")
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "dynfly.train",
            "-cd",
            str(sweeps),
            "-cn",
            "bad",
            f"hydra.run.dir={tmp_path / 'run'}",
        ],
        cwd=REPO_ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    file = os.path.realpath(sweeps / "bad.yaml")
    assert done.returncode == 1
    assert "Traceback" not in done.stderr
    assert (
        f"{file}:5:1: YAML syntax error: expected the node content, but found '<stream end>'" in done.stderr
    )
    assert not (tmp_path / "run").exists()
