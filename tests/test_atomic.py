"""Files replaced whole or not at all: a failed write leaves the old file and no temporary behind; a features
export that stops halfway leaves no manifest to read the folder by."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from dynfly.atomic import atomic_write, atomic_write_text


def test_a_write_replaces_the_file_and_a_failed_one_leaves_it(tmp_path: Path) -> None:
    path = atomic_write_text(tmp_path / "metrics.json", '{"old": 1}')
    assert path.read_text() == '{"old": 1}'

    def half_then_fail(tmp: Path) -> None:
        tmp.write_text('{"new": ')
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, half_then_fail)
    assert path.read_text() == '{"old": 1}'
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.json"]  # no temporary left
    atomic_write_text(path, '{"new": 2}')
    assert path.read_text() == '{"new": 2}' and len(list(tmp_path.iterdir())) == 1


def test_a_features_export_that_stops_halfway_leaves_no_readable_folder(tmp_path: Path) -> None:
    """Before, the old manifest stayed beside shards of the new export, read as one dataset of two front-ends."""
    from dynfly.data import schema
    from dynfly.data.features import MANIFEST, FeaturesSource, FeaturesWriter
    from dynfly.errors import MissingFileError

    def batch(value: float) -> dict:
        wp = torch.full((2, 7, 3), value)
        return {
            schema.CONTEXT: torch.full((2, 4), value),
            schema.PRED_TARGET: wp[:, 4],
            schema.WAYPOINTS: wp,
            schema.TARGET: wp[:, 4],
            schema.EPISODE: torch.tensor([0, 0]),
            schema.FRAME: torch.arange(2),
        }

    first = FeaturesWriter(tmp_path / "f", horizon=7)
    first.add("train", batch(1.0), ["ep"])
    assert FeaturesSource(first.close()).dataset("train", 7, 4).tensors[schema.CONTEXT].unique().tolist() == [
        1.0
    ]
    second = FeaturesWriter(tmp_path / "f", horizon=7, shard_size=2)
    second.add("train", batch(2.0), ["ep"])  # a full shard: written over the first export's
    assert not (tmp_path / "f" / MANIFEST).exists()  # the export is cut short here, before close()
    with pytest.raises(MissingFileError, match=MANIFEST):
        FeaturesSource(tmp_path / "f")


def test_the_temporary_file_is_a_sibling_of_the_target(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A temporary file in the system temp folder made ``os.replace`` fail across file systems (a run dir on
    another disk than /tmp); it must be ``.NAME.XXXX.tmp`` beside the file it replaces."""
    import os

    import dynfly.atomic

    replaced: list[tuple[Path, Path]] = []
    real_replace = os.replace

    def recording(src, dst) -> None:
        replaced.append((Path(src), Path(dst)))
        real_replace(src, dst)

    monkeypatch.setattr(dynfly.atomic.os, "replace", recording)
    target = tmp_path / "run" / "metrics.json"
    target.parent.mkdir()
    atomic_write_text(target, "{}")
    ((src, dst),) = replaced
    assert dst == target and src.parent == target.parent
    assert src.name.startswith(".metrics.json.") and src.name.endswith(".tmp")
    assert target.read_text() == "{}" and not src.exists()


def test_text_is_written_as_utf8_under_an_ascii_locale(tmp_path: Path) -> None:
    """Without ``encoding="utf-8"`` the text went out in the locale's encoding: under ``LC_ALL=C`` (a bare
    container or cron) the ↑ / ± of a table raised UnicodeEncodeError."""
    import os
    import subprocess
    import sys

    target = tmp_path / "table.md"
    env = {**os.environ, "LC_ALL": "C", "LANG": "C", "PYTHONUTF8": "0", "PYTHONCOERCECLOCALE": "0"}
    # the text as escapes: under LC_ALL=C the command line itself must be ASCII
    code = "import sys; from dynfly.atomic import atomic_write_text; atomic_write_text(sys.argv[1], 'SR\\u2191 \\xb1')"
    done = subprocess.run(
        [sys.executable, "-c", code, str(target)], env=env, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert target.read_bytes() == "SR↑ ±".encode()
