"""The typed-in published numbers agree with each other wherever the paper repeats a row."""

from __future__ import annotations

import pytest

from dynfly.paper_tables import PAPER_TABLES, paper_table


def values(table: str, row: str) -> dict:
    return paper_table(table).row(row).values


def test_repeated_rows_agree() -> None:
    dynfly = values("unseen", "DynFly")
    assert values("component_ablation", "DynFly Full") == dynfly
    assert values("dyn_strength", "Base Dyn") == dynfly
    assert values("dyn_strength", "No Dyn") == values("component_ablation", "B-spline DiT")
    assert values("compatibility", "SpatialFly")["full"] == values("unseen", "SpatialFly")["full"]


def test_compatibility_improvement_is_the_difference() -> None:
    table = paper_table("compatibility")
    plus, base, gain = (table.row(r).values["full"] for r in ("SpatialFly +Dyn", "SpatialFly", "Improvement"))
    for metric in table.metrics:
        assert plus[metric] - base[metric] == pytest.approx(gain[metric], abs=0.006)


def test_every_row_has_every_cell() -> None:
    for table in PAPER_TABLES.values():
        for row in table.rows:
            assert list(row.values) == list(table.difficulties)
            for cells in row.values.values():
                assert list(cells) == list(table.metrics)
    assert values("unseen", "TravelUAV")["full"]["NDTW"] is None  # a dash in the paper
    assert values("seen", "Human")["hard"]["SPL"] == 79.85
    with pytest.raises(KeyError, match="known"):
        paper_table("bar_full")


def test_a_label_repeated_across_blocks_needs_its_group() -> None:
    """The seen table has DynFly in its 25% and its 100% block: the bare label must not pick one silently."""
    seen = paper_table("seen")
    with pytest.raises(
        KeyError, match=r"'DynFly' is in the blocks \['25% Training Data', '100% Training Data'\]"
    ):
        seen.row("DynFly")
    assert seen.row("DynFly", "100% Training Data").values["full"]["SR"] == 40.62
    assert seen.row("DynFly", "25% Training Data").values["full"]["SR"] == 32.93
    assert seen.row("Human").values["full"]["SR"] == 94.51
    with pytest.raises(KeyError, match=r"no row 'CMA' in the block '25% Training Data'"):
        seen.row("CMA", "25% Training Data")


# Every number cell of every table of the paper (dynfly-paper.tex), transcribed by hand from the .tex: per table its
# \label, metric columns, difficulties and rows as (label, block heading, cells in the paper's order: all metrics of
# Full, then Easy, then Hard). `_` is a dash. The paper itself is not in the repository, so this copy is the reference.
_ = None
# fmt: off
GOLDEN: dict[str, tuple[str, tuple[str, ...], tuple[str, ...], list[tuple[str, str, list[float | None]]]]] = {
    "seen": ("tab:seen_results", ("NE", "SR", "OSR", "SPL"), ("full", "easy", "hard"), [
        ("Human", "", [14.15, 94.51, 94.51, 77.84, 11.68, 95.44, 95.44, 76.19, 17.16, 93.37, 93.37, 79.85]),
        ("TravelUAV", "25% Training Data", [132.59, 11.59, 24.50, 10.45, 85.75, 14.11, 30.35, 12.34, 181.19, 8.98, 18.43, 8.48]),
        ("OpenVLN", "25% Training Data", [125.97, 14.39, 28.03, 12.94, 87.96, 15.22, 30.64, 13.31, 175.54, 13.32, 24.62, 12.55]),
        ("SpatialFly", "25% Training Data", [113.31, 16.84, 38.36, 14.58, 70.13, 18.60, 48.15, 16.12, 162.90, 14.82, 27.02, 12.81]),
        ("DynFly", "25% Training Data", [63.96, 32.93, 64.25, 27.24, 44.63, 34.70, 68.07, 27.19, 86.15, 30.91, 59.85, 27.31]),
        ("Random Action", "100% Training Data", [222.20, 0.14, 0.21, 0.07, 142.07, 0.26, 0.39, 0.13, 320.12, 0.00, 0.00, 0.00]),
        ("Fixed Action", "100% Training Data", [188.61, 2.27, 8.16, 1.40, 121.36, 3.48, 11.48, 2.14, 270.69, 0.79, 4.09, 0.49]),
        ("CMA", "100% Training Data", [135.73, 8.37, 18.72, 7.90, 84.89, 11.48, 24.52, 10.68, 197.77, 4.57, 11.65, 4.51]),
        ("TravelUAV", "100% Training Data", [106.28, 16.10, 44.26, 14.30, 68.78, 18.84, 47.61, 16.39, 152.04, 12.76, 40.16, 11.76]),
        ("TravelUAV-DA", "100% Training Data", [98.66, 17.45, 48.87, 15.76, 66.40, 20.26, 51.23, 18.10, 138.04, 14.02, 45.98, 12.90]),
        ("NavFoM", "100% Training Data", [93.05, 29.17, 49.24, 25.03, 58.98, 32.91, 53.16, 27.87, 143.83, 23.58, 43.40, 20.80]),
        ("LongFly", "100% Training Data", [60.02, 36.39, 65.87, 31.07, 38.10, 38.52, 71.90, 31.24, 85.20, 33.94, 58.94, 30.88]),
        ("SpatialFly", "100% Training Data", [58.05, 38.54, 68.62, 33.43, 34.41, 39.59, 74.14, 33.61, 84.76, 37.33, 62.27, 33.22]),
        ("DynFly", "100% Training Data", [53.66, 40.62, 69.89, 33.33, 33.46, 42.74, 74.27, 33.35, 76.85, 38.18, 64.85, 33.30]),
    ]),
    "unseen": ("tab:unseen_results", ("NDTW", "SDTW", "NE", "SR", "OSR", "SPL"), ("full", "easy", "hard"), [
        ("Random Action", "", [_, _, 225.64, 0.06, 0.06, 0.06, _, _, 164.66, 0.19, 0.19, 0.19, _, _, 280.58, 0.00, 0.00, 0.00]),
        ("Fixed Action", "", [_, _, 193.30, 1.76, 5.36, 1.09, _, _, 140.33, 3.19, 8.08, 1.88, _, _, 245.96, 0.85, 3.08, 0.55]),
        ("CMA", "", [_, _, 147.27, 4.98, 12.41, 4.74, _, _, 102.54, 8.03, 17.52, 7.52, _, _, 191.30, 2.76, 7.53, 2.71]),
        ("TravelUAV", "", [_, _, 130.60, 11.41, 31.13, 10.45, _, _, 96.27, 12.47, 33.31, 11.29, _, _, 167.49, 10.62, 28.91, 9.80]),
        ("NavFoM", "", [_, _, 118.34, 15.63, 30.46, 14.21, _, _, 89.77, 16.98, 32.22, 15.35, _, _, 155.69, 14.35, 27.79, 13.16]),
        ("LongFly", "", [9.31, 5.57, 91.84, 24.19, 43.86, 20.84, 9.09, 5.31, 69.16, 22.89, 43.24, 18.66, 9.51, 5.81, 112.02, 25.36, 44.41, 22.76]),
        ("SpatialFly", "", [11.20, 6.50, 87.82, 25.46, 44.41, 21.76, 10.20, 6.04, 64.49, 25.17, 44.18, 20.36, 12.08, 6.91, 108.56, 25.71, 44.63, 23.01]),
        ("DynFly", "", [15.89, 8.90, 83.31, 27.60, 49.28, 23.57, 14.21, 7.96, 64.85, 26.10, 46.72, 21.26, 17.38, 9.73, 99.73, 28.93, 51.55, 25.63]),
    ]),
    "component_ablation": ("tab:component_ablation", ("NDTW", "SDTW", "NE", "SR", "OSR", "SPL"), ("full", "easy", "hard"), [
        ("MLP Head", "", [12.30, 6.38, 92.87, 23.69, 43.54, 20.22, 11.39, 5.68, 68.28, 22.76, 42.84, 18.18, 13.11, 7.01, 114.73, 24.52, 44.17, 22.04]),
        ("B-spline Head", "", [13.72, 7.60, 92.43, 24.51, 44.30, 21.21, 13.04, 6.91, 69.40, 23.96, 43.51, 19.68, 14.32, 8.05, 112.91, 25.00, 45.00, 22.58]),
        ("B-spline DiT", "", [13.91, 8.11, 89.35, 27.28, 45.49, 22.63, 12.69, 7.03, 66.50, 25.44, 45.11, 19.87, 14.99, 9.08, 109.67, 28.93, 45.83, 25.09]),
        ("DynFly Full", "", [15.89, 8.90, 83.31, 27.60, 49.28, 23.57, 14.21, 7.96, 64.85, 26.10, 46.72, 21.26, 17.38, 9.73, 99.73, 28.93, 51.55, 25.63]),
    ]),
    "dyn_strength": ("tab:ablation_dynamics_strength", ("NDTW", "SDTW", "NE", "SR", "OSR", "SPL"), ("full", "easy", "hard"), [
        ("No Dyn", "", [13.91, 8.11, 89.35, 27.28, 45.49, 22.63, 12.69, 7.03, 66.50, 25.44, 45.11, 19.87, 14.99, 9.08, 109.67, 28.93, 45.83, 25.09]),
        ("Weak Dyn", "", [13.29, 7.53, 94.50, 24.70, 42.66, 20.89, 12.81, 7.23, 65.42, 25.03, 45.25, 19.99, 13.72, 7.79, 120.37, 24.40, 40.36, 21.70]),
        ("Base Dyn", "", [15.89, 8.90, 83.31, 27.60, 49.28, 23.57, 14.21, 7.96, 64.85, 26.10, 46.72, 21.26, 17.38, 9.73, 99.73, 28.93, 51.55, 25.63]),
        ("Strong Dyn", "", [14.08, 7.42, 88.89, 25.27, 45.56, 21.16, 13.35, 6.65, 66.57, 23.56, 45.11, 18.51, 14.72, 8.11, 108.73, 26.79, 45.95, 23.52]),
    ]),
    "traj_quality": ("tab:traj_quality_dyn", ("SmoothMean", "SmoothVar", "TurnMean", "TurnVar"), ("full", "easy", "hard"), [
        ("No Dyn", "", [0.249, 35.359, 0.185, 0.044, 0.255, 10.825, 0.190, 0.051, 0.247, 47.541, 0.183, 0.041]),
        ("Base Dyn", "", [0.198, 4.759, 0.158, 0.036, 0.215, 7.984, 0.164, 0.042, 0.190, 3.179, 0.156, 0.032]),
        ("Strong Dyn", "", [0.219, 26.718, 0.162, 0.035, 0.235, 37.983, 0.166, 0.040, 0.211, 21.120, 0.160, 0.033]),
    ]),
    "compatibility": ("tab:dyn_module", ("NDTW", "SDTW", "NE", "SR", "OSR", "SPL"), ("full",), [
        ("SpatialFly", "", [11.20, 6.50, 87.82, 25.46, 44.41, 21.76]),
        ("SpatialFly +Dyn", "", [13.76, 7.71, 82.54, 27.60, 48.77, 23.65]),
        ("Improvement", "", [2.56, 1.21, -5.28, 2.14, 4.36, 1.89]),
    ]),
}
# fmt: on


def test_the_golden_copy_covers_every_cell_of_every_table() -> None:
    """A golden table short of a row or a cell would let a mistyped number in it go unchecked."""
    assert sorted(GOLDEN) == sorted(PAPER_TABLES)
    for key, (_label, metrics, difficulties, rows) in GOLDEN.items():
        for row_label, _group, cells in rows:
            assert len(cells) == len(metrics) * len(difficulties), (key, row_label)


@pytest.mark.parametrize("key", sorted(GOLDEN))
def test_every_published_number_matches_the_paper(key: str) -> None:
    """Published numbers mistyped in paper_tables.py (LongFly Full NE 91.84 -> 91.48, TravelUAV 25% Easy SR
    14.11 -> 14.41, Strong Dyn SmoothVar 26.718 -> 26.178) went unnoticed: every cell is compared with a copy
    transcribed from the paper's .tex, and so are each table's label, columns, row order and block headings."""
    tex_label, metrics, difficulties, rows = GOLDEN[key]
    table = PAPER_TABLES[key]
    assert (table.tex_label, table.metrics, table.difficulties) == (tex_label, metrics, difficulties)
    assert [(r.label, r.group) for r in table.rows] == [(label, group) for label, group, _cells in rows]
    wrong = []
    for row, (label, group, cells) in zip(table.rows, rows):
        for i, level in enumerate(difficulties):
            for j, metric in enumerate(metrics):
                paper = cells[i * len(metrics) + j]
                typed = row.values[level][metric]
                if typed != paper or (typed is None) != (paper is None):
                    wrong.append(f"{label} ({group or '-'}) {level} {metric}: typed {typed}, paper {paper}")
    assert wrong == []
