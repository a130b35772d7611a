"""Config -> objects: the one place that turns a composed Hydra config into a datamodule, front-end, head and module.

Entry points (train, evaluate, export, the MotionLayer) all build through here, so a plugin head is checked and a
bad option is reported the same way everywhere.
"""

from __future__ import annotations

from typing import Any

from hydra.errors import InstantiationException
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import MissingMandatoryValue

from dynfly.checks import flag
from dynfly.errors import ConfigError
from dynfly.front_ends.base import FrontEnd
from dynfly.heads.base import TrajectoryHead


def _instantiate(node: DictConfig, what: str, **kwargs: Any) -> Any:
    """``instantiate`` with an error that names the config group, its ``_target_`` and, for plugins, the file."""
    target = node.get("_target_", "<no _target_>")
    try:
        return instantiate(node, **kwargs)
    except InstantiationException as exc:
        reason = " ".join(str(exc.__cause__ or exc).split())  # one line, as every dynfly error is
        raise ConfigError(f"{what}: cannot build {target!r}: {reason}") from exc
    except MissingMandatoryValue as exc:
        key = exc.full_key or what
        raise ConfigError(f"{key} is required (it is ??? in the config): set {key}=...") from exc


PRECOMPUTED_FRONT_END = "dynfly.front_ends.precomputed.PrecomputedFrontEnd"
FEATURES_SOURCE = "dynfly.data.features.FeaturesSource"


def check_config(cfg: DictConfig) -> None:
    """Cross-setting checks Hydra cannot express, run before any data is built or any step is trained: the horizon
    of data and head, the history of data and front-end, and a front-end that can read the data's batches."""
    horizon = cfg.get("horizon")
    if horizon is None or int(horizon) < 2:
        raise ConfigError(f"horizon must be an integer >= 2 (a trajectory needs two points), got {horizon!r}")
    _same(cfg, "head.horizon", "data.horizon", "set the top-level `horizon`")
    if _built_in(OmegaConf.select(cfg, "front_end._target_")):  # a plugin's `history` may mean something else
        _same(cfg, "front_end.history", "data.history", "leave it at its default, ${data.history}")
    _check_front_end_reads_data(cfg)


def _built_in(target: object) -> bool:
    from dynfly.plugins import origin_of

    return target is not None and origin_of(str(target)) == "built-in"


def _same(cfg: DictConfig, key: str, data_key: str, fix: str) -> None:
    value, data_value = OmegaConf.select(cfg, key), OmegaConf.select(cfg, data_key)
    if value is not None and data_value is not None and int(value) != int(data_value):
        raise ConfigError(f"{key}={value} differs from {data_key}={data_value}; {fix}")


def _check_front_end_reads_data(cfg: DictConfig) -> None:
    """``front_end=precomputed`` reads the context that only ``data=features`` batches hold; a built-in front-end
    with an encoder reads the observations that ``data=features`` batches do not hold."""
    front_end = str(OmegaConf.select(cfg, "front_end._target_", default=""))
    source = str(OmegaConf.select(cfg, "data.source._target_", default=""))
    if not front_end or not source:
        return
    if front_end == PRECOMPUTED_FRONT_END and source != FEATURES_SOURCE:
        raise ConfigError(
            f"front_end=precomputed reads precomputed context from the batch, which data.source._target_={source!r} "
            "does not write: pair it with data=features (python -m dynfly.export_features writes them)"
        )
    if source == FEATURES_SOURCE and front_end != PRECOMPUTED_FRONT_END and _built_in(front_end):
        raise ConfigError(
            f"data=features holds precomputed context, not the observations front_end._target_={front_end!r} "
            "encodes: pair it with front_end=precomputed"
        )


def _choice(group: str) -> str | None:
    """The option name chosen for ``group`` in the current Hydra run (names the yaml in plugin errors)."""
    from hydra.core.hydra_config import HydraConfig

    return HydraConfig.get().runtime.choices.get(group) if HydraConfig.initialized() else None


def build_front_end(cfg: DictConfig) -> FrontEnd:
    """The front-end of ``cfg.front_end``; a plugin's is imported and contract-checked with one clear error."""
    from dynfly.plugins import instantiate_front_end, origin_of

    if origin_of(str(cfg.front_end.get("_target_"))) != "built-in":
        return instantiate_front_end(cfg.front_end, option=_choice("front_end"))
    return _instantiate(cfg.front_end, "front_end")


def build_head(cfg: DictConfig) -> TrajectoryHead:
    """The head of ``cfg.head`` with the dynamic-aware loss of ``cfg.loss``; plugins are contract-checked."""
    from dynfly.plugins import instantiate_head, origin_of

    dyn_loss = _instantiate(cfg.loss, "loss")
    if origin_of(str(cfg.head.get("_target_"))) != "built-in":
        return instantiate_head(
            cfg.head,
            dyn_loss=dyn_loss,
            context_dim=int(cfg.front_end.context_dim),
            horizon=int(cfg.horizon),
            option=_choice("head"),
        )
    return _instantiate(cfg.head, "head", dyn_loss=dyn_loss)


def build_datamodule(cfg: DictConfig):
    """The data module of ``cfg.data``, its source checked against the front-end it feeds."""
    datamodule = _instantiate(cfg.data, "data")
    check_front_end_fits_source(cfg, datamodule.source)
    return datamodule


def check_front_end_fits_source(cfg: DictConfig, source: object) -> None:
    """A source of precomputed context (``data=features``: its ``context_shape`` ``[D]`` or ``[M, D]``) must have
    the width ``front_end.context_dim``; checked when the data is built, before the fit (it was found at the first
    validation batch)."""
    shape = getattr(source, "context_shape", None)
    width = OmegaConf.select(cfg, "front_end.context_dim")
    if shape and width is not None and int(width) != int(shape[-1]):
        raise ConfigError(
            f"front_end.context_dim={width} but the features at data.source.path={str(source.path)!r} hold context "
            f"{list(shape)} (width {shape[-1]}): set size.context_dim={shape[-1]}"
        )


def build_source(cfg: DictConfig):
    """The data source of ``cfg.data.source`` alone (no data module); errors name ``data.source``."""
    return _instantiate(cfg.data.source, "data.source")


def build_trainer(cfg: DictConfig, **kwargs: Any):
    """The Lightning ``Trainer`` of ``cfg.trainer`` (``kwargs``: its loggers and callbacks); a bad setting is one
    :class:`ConfigError` naming it."""
    return _instantiate(cfg.trainer, "trainer", **kwargs)


def build_named(group: DictConfig | None, name: str) -> list[Any]:
    """The items of a config group of named items (``logger``, ``callbacks``), in order; ``null`` entries (and
    entries without a ``_target_``) are switched off, and one that cannot be built is a :class:`ConfigError`
    naming ``<name>.<key>``."""
    if not group:
        return []
    return [
        _instantiate(node, f"{name}.{key}")
        for key, node in group.items()
        if node is not None and "_target_" in node
    ]


def build_module(cfg: DictConfig):
    """The :class:`~dynfly.module.MotionModule` of a config, with the resolved config stored for checkpoints."""
    from dynfly.module import MotionModule

    check_config(cfg)
    front_end = build_front_end(cfg)
    head = build_head(cfg)
    optimizer = _instantiate(cfg.optim, "optim")
    scheduler_cfg = OmegaConf.to_container(cfg.scheduler, resolve=True) if cfg.get("scheduler") else {}
    interval = scheduler_cfg.pop("interval", "step") if scheduler_cfg else "step"
    scheduler = _instantiate(OmegaConf.create(scheduler_cfg), "scheduler") if scheduler_cfg else None
    return MotionModule(
        front_end=front_end,
        head=head,
        optimizer=optimizer,
        scheduler=scheduler,
        scheduler_interval=interval,
        detach_target=flag("front_end.detach_target", cfg.front_end.get("detach_target", True)),
        eval_steps=cfg.eval.get("steps"),
        config=resolved_config(cfg),
    )


def resolved_config(cfg: DictConfig) -> dict:
    """The config as a plain dict, interpolations resolved, ``hydra`` dropped (stored in every checkpoint), with the
    run's config-group choices under ``options`` where Hydra runs it (``{"head": "spline_dit", ...}``, as
    ``metrics.json`` has them: ``evaluate`` reports them for the checkpoint).

    A node that cannot resolve outside a Hydra run (``paths.output_dir`` under the compose API) is kept unresolved.
    """
    from dynfly.run_info import hydra_choices

    choices = hydra_choices()
    out: dict = {"options": choices} if choices else {}
    for key in cfg:
        if key == "hydra":
            continue
        node = cfg[key]
        if not OmegaConf.is_config(node):
            out[key] = node
            continue
        try:
            out[key] = OmegaConf.to_container(node, resolve=True)
        except Exception:  # e.g. ${hydra:...} under the compose API
            out[key] = OmegaConf.to_container(node, resolve=False)
    return out
