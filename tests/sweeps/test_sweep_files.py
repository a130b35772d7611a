"""Every sweep file composes through conf/, expands to the expected jobs, and each job composes to its variant."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, OmegaConf

from dynfly.aggregate import expected_jobs, split_override
from dynfly.paper_tables import PAPER_TABLES

REPO = Path(__file__).resolve().parents[2]
SWEEPS = REPO / "sweeps"
# name -> number of jobs (swept values x 3 seeds)
EXPECTED = {
    "components": 12,
    "control_points": 12,
    "dyn_strength": 12,
    "data_fraction": 15,
    "compatibility": 6,
    "main": 18,
}


def compose_sweep(name: str, overrides: list[str] | None = None) -> DictConfig:
    GlobalHydra.instance().clear()
    try:
        with initialize_config_dir(version_base="1.3", config_dir=str(SWEEPS)):
            return compose(config_name=name, overrides=overrides or [], return_hydra_config=True)
    finally:
        GlobalHydra.instance().clear()


def test_every_sweep_file_is_listed() -> None:
    assert sorted(p.stem for p in SWEEPS.glob("*.yaml")) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_header_names_the_paper_result(name: str) -> None:
    text = (SWEEPS / f"{name}.yaml").read_text()
    assert text.startswith("# Reproduces the paper's")
    assert re.search(r"(Table|Figure) (tab|fig):\w+", text.split("defaults:")[0])
    assert f"-cd sweeps -cn {name}" in text


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_sweep_composes_and_expands(name: str) -> None:
    cfg = compose_sweep(name)
    assert cfg.hydra.mode.name == "MULTIRUN"
    assert list(cfg.hydra.searchpath) == ["pkg://dynfly.conf"]
    assert cfg.hydra.callbacks.aggregate._target_ == "dynfly.aggregate.AggregateCallback"
    assert str(cfg.hydra.sweeper.params.seed) == "0,1,2"
    jobs = expected_jobs(cfg)
    assert len(jobs) == EXPECTED[name] == len(set(jobs))
    # the sweep folder may depend on nothing a job changes (experiments set task_name)
    sweep_dir = OmegaConf.to_container(cfg.hydra.sweep, resolve=False)["dir"]
    assert set(re.findall(r"\$\{([^:}]+)", sweep_dir)) <= {"paths.log_dir", "now"}
    assert "%f" in sweep_dir
    # every row of the table selects swept values, and every swept combination has a row
    table = cfg.dynfly_table
    pairs = {split_override(o) for job in jobs for o in job}
    rows = OmegaConf.to_container(table.rows)
    for label, selector in rows.items():
        for key, value in selector.items():
            assert (key.lstrip("+"), str(value)) in pairs, (
                f"{name}: row {label!r} selects {key}={value}, not swept"
            )
    for spec in table.tables:
        assert spec.get("paper") is None or spec.paper in PAPER_TABLES
    assert len(rows) * 3 == EXPECTED[name]


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_every_swept_variant_is_exactly_one_named_row(name: str) -> None:
    """The table's rows and the sweep's variants (jobs without seed) match one to one: no variant falls into an
    unnamed row or shares a row with another, and no row is left without a variant."""
    from dynfly.aggregate.jobs import SweepStatus
    from dynfly.aggregate.overrides import without_seed
    from dynfly.aggregate.tables import group_jobs

    cfg = compose_sweep(name)
    jobs = expected_jobs(cfg)
    groups = group_jobs(SweepStatus(jobs, {}, [], jobs), cfg.dynfly_table.rows)
    assert [g.label for g in groups] == list(cfg.dynfly_table.rows)
    assert sorted(g.overrides for g in groups) == sorted(set(map(without_seed, jobs)))


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_every_job_composes(name: str) -> None:
    """...to the variant it names, and passes the checks ``dynfly.train`` runs before it builds anything."""
    from dynfly.build import check_config
    from dynfly.closed_loop import check_eval_settings

    jobs = expected_jobs(compose_sweep(name))
    for job in jobs[::3]:  # one seed of each variant: seeds differ only in `seed`
        cfg = compose_sweep(name, list(job))
        check_config(cfg)
        check_eval_settings(cfg.eval)
        for override in job:
            key, value = split_override(override)
            if key in ("experiment", "variant", "loss", "head", "front_end"):
                assert OmegaConf.select(cfg, f"hydra.runtime.choices.{key}") == value, (name, override)
            else:
                assert str(OmegaConf.select(cfg, key)) == value, (name, override)


def test_variants_mean_what_the_rows_say() -> None:
    def job(name: str, *overrides: str) -> DictConfig:
        return compose_sweep(name, [*overrides, "seed=0"])

    assert job("data_fraction", "+variant=dynfly_25").data.fraction == 0.25
    assert job("data_fraction", "+variant=expert").policy == "expert"
    assert job("data_fraction", "+variant=fixed_action").head._target_.endswith("FixedHead")
    assert job("data_fraction", "+variant=random_action").head._target_.endswith("RandomHead")
    weak = job("dyn_strength", "loss=weak_dyn").loss
    assert (weak.vel, weak.acc, weak.head) == (0.1, 0.025, 0.025)
    assert job("control_points", "head.n_ctrl=12").head.n_ctrl == 12
    main = job("main", "front_end=spatialfly", "head=bspline")
    assert main.hydra.runtime.choices.front_end == "spatialfly" and main.head._target_.endswith("BSplineHead")


def test_command_line_sweeps_and_launchers_compose() -> None:
    cfg = compose_sweep("components", ["debug=fast", "hydra/launcher=joblib"])
    assert cfg.hydra.launcher._target_.endswith("JoblibLauncher")
    # a command-line sweep (recorded in hydra.overrides.task of multirun.yaml) replaces the file's seeds
    cfg = compose_sweep("components", ["debug=fast"])
    cfg.hydra.overrides.task = ["seed=0,1", "debug=fast"]
    jobs = expected_jobs(cfg)
    assert len(jobs) == 8 and all(
        any(o in ("seed=0", "seed=1") for o in j) and "debug=fast" in j for j in jobs
    )


def test_the_package_search_path_is_available() -> None:
    """``pkg://dynfly.conf`` needs ``dynfly/conf`` to be a regular package (Hydra looks for its __init__.py)."""
    from hydra._internal.core_plugins.importlib_resources_config_source import ImportlibResourcesConfigSource

    source = ImportlibResourcesConfigSource(provider="test", path="pkg://dynfly.conf")
    assert source.available(), "pkg://dynfly.conf is not a package: add an empty conf/__init__.py"
    assert source.is_config("train")


def _paper_specs() -> list[tuple[str, dict]]:
    """``(sweep name, table spec)`` of every table of every shipped sweep file that names a published table."""
    found = []
    for name in sorted(EXPECTED):
        table = OmegaConf.to_container(compose_sweep(name).dynfly_table, resolve=False)
        found += [(name, spec) for spec in table.get("tables") or [] if spec.get("paper")]
    return found


def test_a_paper_table_reads_the_split_the_paper_reports() -> None:
    """components.yaml's ``splits: [test_unseen]`` -> ``[test_seen]`` measured the component ablation on another
    split than its published rows, which the table then left blank (the published block shows only its own split)."""
    specs = _paper_specs()
    assert {spec["paper"] for _, spec in specs} == set(PAPER_TABLES)  # every published table has a sweep
    for name, spec in specs:
        assert spec["splits"] == [PAPER_TABLES[spec["paper"]].split], (name, spec["key"])


def test_a_paper_table_shows_every_published_column() -> None:
    """data_fraction.yaml's metrics lost OSR: the Test Seen table printed three of the paper's four columns. Each
    table naming a published one has its metrics in the paper's order, and its difficulties (compatibility: Full
    only)."""
    for name, spec in _paper_specs():
        paper = PAPER_TABLES[spec["paper"]]
        assert spec["metrics"] == list(paper.metrics), (name, spec["key"])
        assert spec.get("difficulties", ["full", "easy", "hard"]) == list(paper.difficulties), (
            name,
            spec["key"],
        )


def test_a_row_stating_a_training_fraction_trains_on_it() -> None:
    """data_fraction.yaml's 25% and 100% row selectors swapped: the row labelled 25% showed the run on all the
    training episodes. Every row whose label states a percentage composes to that data.fraction."""
    checked = []
    for name in sorted(EXPECTED):
        for label, selector in OmegaConf.to_container(compose_sweep(name).dynfly_table.rows).items():
            stated = re.search(r"(\d+(?:\.\d+)?)%", label)
            if stated is None:
                continue
            cfg = compose_sweep(name, [*(f"{key}={value}" for key, value in selector.items()), "seed=0"])
            assert cfg.data.fraction == float(stated.group(1)) / 100, (name, label)
            checked.append((name, label))
    assert checked == [
        ("data_fraction", "DynFly (25% Training Data)"),
        ("data_fraction", "DynFly (100% Training Data)"),
    ]
