"""The key=value arguments of dynfly.export / dynfly.export_features: OmegaConf's grammar, each bad one a
ConfigError naming it."""

from __future__ import annotations

import pytest

from dynfly.cli_arguments import key_value_arguments
from dynfly.errors import ConfigError

KNOWN = {"command": "dynfly.x", "known": ("ckpt_path", "out", "steps"), "required": ("ckpt_path", "out")}


def test_values_are_read_with_omegaconfs_grammar() -> None:
    args = key_value_arguments(["ckpt_path=a.ckpt", "out=o/m.pt2", "steps=4"], "usage", **KNOWN)
    assert dict(args) == {"ckpt_path": "a.ckpt", "out": "o/m.pt2", "steps": 4}
    grouped = key_value_arguments(
        ["ckpt_path=a", "out=o", "data.source.root=/d", "data.batch_size=8"],
        "usage",
        groups=("data",),
        **KNOWN,
    )
    assert grouped.data.source.root == "/d" and grouped.data.batch_size == 8


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["out=o"], "ckpt_path=... is required (--help: usage)"),
        (["ckpt_path=a"], "out=... is required (--help: usage)"),
        (
            ["ckpt_path=a", "out=o", "step=4"],
            "step: not an argument of dynfly.x; known: ckpt_path, out, steps",
        ),
        (
            ["ckpt_path=a", "out=o", "a=1", "b.c=2"],
            "a, b: not arguments of dynfly.x; known: ckpt_path, out, steps",
        ),
        (
            ["ckpt_path=a", "out=[o,"],
            "ckpt_path=a out=[o,: not key=value arguments: while parsing a flow node",
        ),
    ],
)
def test_a_bad_argument_is_one_line_naming_it(argv: list[str], message: str) -> None:
    with pytest.raises(ConfigError) as error:
        key_value_arguments(argv, "usage", **KNOWN)
    assert str(error.value).startswith(message) and "\n" not in str(error.value)


def test_a_hint_says_why_a_name_is_refused() -> None:
    with pytest.raises(
        ConfigError, match=r"known: ckpt_path, out, steps and data\.\* \(the front-end is fixed\)$"
    ):
        key_value_arguments(
            ["ckpt_path=a", "out=o", "front_end.x=1"],
            "usage",
            groups=("data",),
            hint="the front-end is fixed",
            **KNOWN,
        )


@pytest.mark.parametrize("flag", ["-h", "--help", "help"])
def test_help_prints_the_usage_and_exits_0(flag: str, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as stop:
        key_value_arguments(["ckpt_path=a", flag], "python -m dynfly.x ckpt_path=... out=...", **KNOWN)
    assert stop.value.code == 0 and capsys.readouterr().out == "python -m dynfly.x ckpt_path=... out=...\n"


def test_a_required_argument_given_as_null_is_still_missing() -> None:
    """``ckpt_path=null`` passed the required check (the key is there, its value None) and failed later, far from
    the argument."""
    with pytest.raises(ConfigError) as error:
        key_value_arguments(["ckpt_path=null", "out=o"], "usage", **KNOWN)
    assert str(error.value) == "ckpt_path=... is required (--help: usage)"
