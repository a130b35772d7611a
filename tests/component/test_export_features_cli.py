"""``python -m dynfly.export_features``: a missing or bad argument, checkpoint or split is one line and status 1."""

from __future__ import annotations

from pathlib import Path

import pytest

from dynfly.export_features import main, split_names


@pytest.mark.parametrize(
    ("args", "line"),
    [
        ([], "ckpt_path=... is required (--help: usage)"),
        (["ckpt_path=a.ckpt"], "out=... is required (--help: usage)"),
        (
            ["ckpt_path=a.ckpt", "out=o", "splits=[train,"],
            "ckpt_path=a.ckpt out=o splits=[train,: not key=value",
        ),
        (
            ["ckpt_path=a.ckpt", "out=o", "splits=train,tset_seen"],
            "splits='train,tset_seen': unknown split(s) ['tset_seen']",
        ),
        (["ckpt_path=a.ckpt", "out=o", "batch_size=0"], "batch_size=0: expected an integer >= 1"),
        (["ckpt_path={tmp}/absent.ckpt", "out=o"], "ckpt_path='{tmp}/absent.ckpt': no such checkpoint file"),
        (  # was silently ignored: the front-end is built from the checkpoint, as trained
            ["ckpt_path=a.ckpt", "out=o", "front_end.context_tokens=true", "seed=3"],
            "front_end, seed: not arguments of dynfly.export_features; known: ckpt_path, out, splits, batch_size "
            "and data.* (the front-end is the checkpoint's, as trained)",
        ),
    ],
)
def test_a_bad_argument_is_one_line(
    args: list[str], line: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    with pytest.raises(SystemExit) as stop:
        main([a.format(tmp=tmp_path) for a in args])
    assert str(stop.value.code).startswith(f"dynfly.export_features: error: {line.format(tmp=tmp_path)}")


def test_help_prints_the_usage(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["--help"])
    assert stop.value.code == 0
    assert "python -m dynfly.export_features ckpt_path=" in capsys.readouterr().out


def test_split_names() -> None:
    assert split_names(None) == ["train", "val", "test_seen", "unseen_map", "unseen_object"]
    assert split_names("train, test_seen") == ["train", "test_seen"]
    assert split_names(["val"]) == ["val"]
    with pytest.raises(ValueError, match=r"splits='': names no split; known: train, val"):
        split_names("")
