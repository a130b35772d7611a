"""The DynFly paper's published numbers (OpenUAV benchmark), typed in from its tables for side-by-side display.

Each :class:`PaperTable` holds one table of the paper: its split, metric columns and rows of
``{difficulty: {metric: value}}`` (percent; NE in metres; trajectory quality as printed). ``None`` marks a value
the paper prints as a dash (unavailable, not zero). The control-point sensitivity figure has no numbers in the
paper, so it has no entry here.

The paper does not name the split of the dynamics-strength and trajectory-quality tables; the dynamics-strength
table's "Base Dyn" row equals the DynFly row of the Test Unseen table, and the trajectory-quality table (no
navigation columns to compare) measures the same three models, so both are recorded as ``test_unseen``. The compatibility table
reports the Full split of Test Unseen only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from dynfly.metrics.names import DIFFICULTIES

PUBLISHED_SOURCE = "published, OpenUAV"


@dataclass(frozen=True)
class PaperRow:
    """One published row; ``group`` is the paper's block heading (e.g. ``25% Training Data``) or ``""``."""

    label: str
    values: dict[str, dict[str, float | None]]
    group: str = ""


@dataclass(frozen=True)
class PaperTable:
    """One table of the paper: ``rows[i].values[difficulty][metric]`` for the listed difficulties and metrics."""

    key: str
    tex_label: str
    caption: str
    split: str
    metrics: tuple[str, ...]
    difficulties: tuple[str, ...]
    rows: tuple[PaperRow, ...]

    def row(self, label: str, group: str | None = None) -> PaperRow:
        """The row named ``label``, in the block ``group`` where the table repeats a label (the seen table's
        25% and 100% blocks both have TravelUAV, SpatialFly and DynFly); an ambiguous label is an error."""
        matches = [r for r in self.rows if r.label == label and (group is None or r.group == group)]
        if len(matches) == 1:
            return matches[0]
        if matches:
            blocks = [r.group for r in matches]
            raise KeyError(f"paper table {self.key!r}: row {label!r} is in the blocks {blocks}; pass group=")
        rows = [f"{r.label} ({r.group})" if r.group else r.label for r in self.rows]
        where = "" if group is None else f" in the block {group!r}"
        raise KeyError(f"paper table {self.key!r} has no row {label!r}{where}; rows: {rows}")


def _row(
    label: str,
    metrics: Sequence[str],
    values: Sequence[float | None],
    difficulties: Sequence[str] = DIFFICULTIES,
    group: str = "",
) -> PaperRow:
    """A row from the paper's flat cell order: all metrics of Full, then Easy, then Hard."""
    if len(values) != len(metrics) * len(difficulties):
        raise ValueError(
            f"paper row {label!r}: {len(values)} values for {len(metrics)}x{len(difficulties)} cells"
        )
    cells = {
        level: dict(zip(metrics, values[i * len(metrics) : (i + 1) * len(metrics)]))
        for i, level in enumerate(difficulties)
    }
    return PaperRow(label=label, values=cells, group=group)


# fmt: off
SEEN = ("NE", "SR", "OSR", "SPL")
NAV = ("NDTW", "SDTW", "NE", "SR", "OSR", "SPL")
QUALITY = ("SmoothMean", "SmoothVar", "TurnMean", "TurnVar")
LOW, FULL = "25% Training Data", "100% Training Data"
_ = None  # a dash in the paper

SEEN_RESULTS = PaperTable(
    key="seen",
    tex_label="tab:seen_results",
    caption="Results on the Test Seen Set (25% and 100% training data)",
    split="test_seen",
    metrics=SEEN,
    difficulties=DIFFICULTIES,
    rows=(
        _row("Human", SEEN, [14.15, 94.51, 94.51, 77.84, 11.68, 95.44, 95.44, 76.19, 17.16, 93.37, 93.37, 79.85]),
        _row("TravelUAV", SEEN, [132.59, 11.59, 24.50, 10.45, 85.75, 14.11, 30.35, 12.34, 181.19, 8.98, 18.43, 8.48], group=LOW),
        _row("OpenVLN", SEEN, [125.97, 14.39, 28.03, 12.94, 87.96, 15.22, 30.64, 13.31, 175.54, 13.32, 24.62, 12.55], group=LOW),
        _row("SpatialFly", SEEN, [113.31, 16.84, 38.36, 14.58, 70.13, 18.60, 48.15, 16.12, 162.90, 14.82, 27.02, 12.81], group=LOW),
        _row("DynFly", SEEN, [63.96, 32.93, 64.25, 27.24, 44.63, 34.70, 68.07, 27.19, 86.15, 30.91, 59.85, 27.31], group=LOW),
        _row("Random Action", SEEN, [222.20, 0.14, 0.21, 0.07, 142.07, 0.26, 0.39, 0.13, 320.12, 0.00, 0.00, 0.00], group=FULL),
        _row("Fixed Action", SEEN, [188.61, 2.27, 8.16, 1.40, 121.36, 3.48, 11.48, 2.14, 270.69, 0.79, 4.09, 0.49], group=FULL),
        _row("CMA", SEEN, [135.73, 8.37, 18.72, 7.90, 84.89, 11.48, 24.52, 10.68, 197.77, 4.57, 11.65, 4.51], group=FULL),
        _row("TravelUAV", SEEN, [106.28, 16.10, 44.26, 14.30, 68.78, 18.84, 47.61, 16.39, 152.04, 12.76, 40.16, 11.76], group=FULL),
        _row("TravelUAV-DA", SEEN, [98.66, 17.45, 48.87, 15.76, 66.40, 20.26, 51.23, 18.10, 138.04, 14.02, 45.98, 12.90], group=FULL),
        _row("NavFoM", SEEN, [93.05, 29.17, 49.24, 25.03, 58.98, 32.91, 53.16, 27.87, 143.83, 23.58, 43.40, 20.80], group=FULL),
        _row("LongFly", SEEN, [60.02, 36.39, 65.87, 31.07, 38.10, 38.52, 71.90, 31.24, 85.20, 33.94, 58.94, 30.88], group=FULL),
        _row("SpatialFly", SEEN, [58.05, 38.54, 68.62, 33.43, 34.41, 39.59, 74.14, 33.61, 84.76, 37.33, 62.27, 33.22], group=FULL),
        _row("DynFly", SEEN, [53.66, 40.62, 69.89, 33.33, 33.46, 42.74, 74.27, 33.35, 76.85, 38.18, 64.85, 33.30], group=FULL),
    ),
)

UNSEEN_RESULTS = PaperTable(
    key="unseen",
    tex_label="tab:unseen_results",
    caption="Results on the Test Unseen Set",
    split="test_unseen",
    metrics=NAV,
    difficulties=DIFFICULTIES,
    rows=(
        _row("Random Action", NAV, [_, _, 225.64, 0.06, 0.06, 0.06, _, _, 164.66, 0.19, 0.19, 0.19, _, _, 280.58, 0.00, 0.00, 0.00]),
        _row("Fixed Action", NAV, [_, _, 193.30, 1.76, 5.36, 1.09, _, _, 140.33, 3.19, 8.08, 1.88, _, _, 245.96, 0.85, 3.08, 0.55]),
        _row("CMA", NAV, [_, _, 147.27, 4.98, 12.41, 4.74, _, _, 102.54, 8.03, 17.52, 7.52, _, _, 191.30, 2.76, 7.53, 2.71]),
        _row("TravelUAV", NAV, [_, _, 130.60, 11.41, 31.13, 10.45, _, _, 96.27, 12.47, 33.31, 11.29, _, _, 167.49, 10.62, 28.91, 9.80]),
        _row("NavFoM", NAV, [_, _, 118.34, 15.63, 30.46, 14.21, _, _, 89.77, 16.98, 32.22, 15.35, _, _, 155.69, 14.35, 27.79, 13.16]),
        _row("LongFly", NAV, [9.31, 5.57, 91.84, 24.19, 43.86, 20.84, 9.09, 5.31, 69.16, 22.89, 43.24, 18.66, 9.51, 5.81, 112.02, 25.36, 44.41, 22.76]),
        _row("SpatialFly", NAV, [11.20, 6.50, 87.82, 25.46, 44.41, 21.76, 10.20, 6.04, 64.49, 25.17, 44.18, 20.36, 12.08, 6.91, 108.56, 25.71, 44.63, 23.01]),
        _row("DynFly", NAV, [15.89, 8.90, 83.31, 27.60, 49.28, 23.57, 14.21, 7.96, 64.85, 26.10, 46.72, 21.26, 17.38, 9.73, 99.73, 28.93, 51.55, 25.63]),
    ),
)

COMPONENT_ABLATION = PaperTable(
    key="component_ablation",
    tex_label="tab:component_ablation",
    caption="Ablation of the trajectory modelling components (Test Unseen)",
    split="test_unseen",
    metrics=NAV,
    difficulties=DIFFICULTIES,
    rows=(
        _row("MLP Head", NAV, [12.30, 6.38, 92.87, 23.69, 43.54, 20.22, 11.39, 5.68, 68.28, 22.76, 42.84, 18.18, 13.11, 7.01, 114.73, 24.52, 44.17, 22.04]),
        _row("B-spline Head", NAV, [13.72, 7.60, 92.43, 24.51, 44.30, 21.21, 13.04, 6.91, 69.40, 23.96, 43.51, 19.68, 14.32, 8.05, 112.91, 25.00, 45.00, 22.58]),
        _row("B-spline DiT", NAV, [13.91, 8.11, 89.35, 27.28, 45.49, 22.63, 12.69, 7.03, 66.50, 25.44, 45.11, 19.87, 14.99, 9.08, 109.67, 28.93, 45.83, 25.09]),
        _row("DynFly Full", NAV, [15.89, 8.90, 83.31, 27.60, 49.28, 23.57, 14.21, 7.96, 64.85, 26.10, 46.72, 21.26, 17.38, 9.73, 99.73, 28.93, 51.55, 25.63]),
    ),
)

DYNAMICS_STRENGTH = PaperTable(
    key="dyn_strength",
    tex_label="tab:ablation_dynamics_strength",
    caption="Effect of the dynamics regularisation strength (lambda_v, lambda_a, lambda_h)",
    split="test_unseen",
    metrics=NAV,
    difficulties=DIFFICULTIES,
    rows=(
        _row("No Dyn", NAV, [13.91, 8.11, 89.35, 27.28, 45.49, 22.63, 12.69, 7.03, 66.50, 25.44, 45.11, 19.87, 14.99, 9.08, 109.67, 28.93, 45.83, 25.09]),
        _row("Weak Dyn", NAV, [13.29, 7.53, 94.50, 24.70, 42.66, 20.89, 12.81, 7.23, 65.42, 25.03, 45.25, 19.99, 13.72, 7.79, 120.37, 24.40, 40.36, 21.70]),
        _row("Base Dyn", NAV, [15.89, 8.90, 83.31, 27.60, 49.28, 23.57, 14.21, 7.96, 64.85, 26.10, 46.72, 21.26, 17.38, 9.73, 99.73, 28.93, 51.55, 25.63]),
        _row("Strong Dyn", NAV, [14.08, 7.42, 88.89, 25.27, 45.56, 21.16, 13.35, 6.65, 66.57, 23.56, 45.11, 18.51, 14.72, 8.11, 108.73, 26.79, 45.95, 23.52]),
    ),
)

TRAJECTORY_QUALITY = PaperTable(
    key="traj_quality",
    tex_label="tab:traj_quality_dyn",
    caption="Trajectory quality under different dynamics regularisation strengths",
    split="test_unseen",
    metrics=QUALITY,
    difficulties=DIFFICULTIES,
    rows=(
        _row("No Dyn", QUALITY, [0.249, 35.359, 0.185, 0.044, 0.255, 10.825, 0.190, 0.051, 0.247, 47.541, 0.183, 0.041]),
        _row("Base Dyn", QUALITY, [0.198, 4.759, 0.158, 0.036, 0.215, 7.984, 0.164, 0.042, 0.190, 3.179, 0.156, 0.032]),
        _row("Strong Dyn", QUALITY, [0.219, 26.718, 0.162, 0.035, 0.235, 37.983, 0.166, 0.040, 0.211, 21.120, 0.160, 0.033]),
    ),
)

COMPATIBILITY = PaperTable(
    key="compatibility",
    tex_label="tab:dyn_module",
    caption="Compatibility of DynFly's motion layer with SpatialFly (Test Unseen, Full)",
    split="test_unseen",
    metrics=NAV,
    difficulties=("full",),
    rows=(
        _row("SpatialFly", NAV, [11.20, 6.50, 87.82, 25.46, 44.41, 21.76], ("full",)),
        _row("SpatialFly +Dyn", NAV, [13.76, 7.71, 82.54, 27.60, 48.77, 23.65], ("full",)),
        _row("Improvement", NAV, [2.56, 1.21, -5.28, 2.14, 4.36, 1.89], ("full",)),
    ),
)

# fmt: on

PAPER_TABLES: dict[str, PaperTable] = {
    t.key: t
    for t in (
        SEEN_RESULTS,
        UNSEEN_RESULTS,
        COMPONENT_ABLATION,
        DYNAMICS_STRENGTH,
        TRAJECTORY_QUALITY,
        COMPATIBILITY,
    )
}


def paper_table(key: str) -> PaperTable:
    """The published table named ``key`` (one of :data:`PAPER_TABLES`), with a clear error otherwise."""
    if key not in PAPER_TABLES:
        raise KeyError(f"no published table {key!r}; known: {', '.join(PAPER_TABLES)}")
    return PAPER_TABLES[key]
