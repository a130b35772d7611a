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
