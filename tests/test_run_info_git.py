"""The git revision a run records is ``-dirty`` for modified tracked files only, not for untracked ones."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from dynfly.run_info import git_revision

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def _git(repo: Path, *args: str) -> str:
    command = ["git", "-c", "user.name=t", "-c", "user.email=t@t", "-c", "commit.gpgsign=false", *args]
    return subprocess.run(command, cwd=repo, check=True, capture_output=True, text=True).stdout.strip()


def test_untracked_files_do_not_make_the_revision_dirty(tmp_path: Path) -> None:
    repo = tmp_path / "repo"  # a scratch repository of the test's own
    repo.mkdir()
    _git(repo, "init", "-q")
    (repo / "tracked.txt").write_text("a\n")
    _git(repo, "add", "tracked.txt")
    _git(repo, "commit", "-q", "-m", "first")
    head = _git(repo, "rev-parse", "HEAD")
    assert git_revision(repo) == head
    (repo / "plugins" / "new_head").mkdir(parents=True)  # e.g. a new plugin folder
    (repo / "plugins" / "new_head" / "head.py").write_text("x = 1\n")
    assert git_revision(repo) == head
    (repo / "tracked.txt").write_text("b\n")
    assert git_revision(repo) == f"{head}-dirty"


def test_the_revision_is_dynflys_whichever_directory_the_run_starts_in(tmp_path: Path, monkeypatch) -> None:
    """Run from another repository (or none), a run recorded that directory's commit (or None)."""
    import dynfly

    package = Path(dynfly.__file__).resolve().parent
    expected = git_revision(package)
    other = tmp_path / "elsewhere"
    other.mkdir()
    _git(other, "init", "-q")
    (other / "x.txt").write_text("x\n")
    _git(other, "add", "x.txt")
    _git(other, "commit", "-q", "-m", "other")
    monkeypatch.chdir(other)
    assert git_revision() == expected and git_revision() != git_revision(other)
