"""Plugin discovery order: the folders of one plugin root are found by name, whatever order they were made in."""

from __future__ import annotations

from pathlib import Path

from dynfly.plugins.discovery import SOURCE_FOLDER, folder_plugins


def test_the_plugins_of_one_root_come_sorted_by_folder_name(tmp_path: Path) -> None:
    """Ten plugin folders made in a scrambled order are listed a0 ... a9 (a name clash resolves by this order)."""
    made = ["a7", "a2", "a9", "a0", "a5", "a3", "a8", "a1", "a6", "a4"]
    for name in made:
        (tmp_path / name / "conf" / "head").mkdir(parents=True)
        (tmp_path / name / "head_code.py").write_text("")
    plugins = folder_plugins(tmp_path, SOURCE_FOLDER)
    assert [p.name for p in plugins] == sorted(made)
    assert all(p.usable and p.modules == ("head_code",) for p in plugins)
