"""A stand-in for ``dynfly.train``: writes a metrics.json from its config (``k=3`` fails), for sweep tests."""

from __future__ import annotations

import json
from pathlib import Path

import hydra
from omegaconf import DictConfig


@hydra.main(version_base="1.3", config_path="conf", config_name="sweep")
def main(cfg: DictConfig) -> float:
    from hydra.core.hydra_config import HydraConfig

    if cfg.k == 3:
        raise RuntimeError("k=3 always fails")
    value = 10.0 * cfg.k + cfg.seed
    cell = {"SR": value, "NE": 100.0 - value, "n": 5}
    closed = {"test_unseen": {"full": cell, "easy": cell, "hard": cell}}
    result = {"closed_loop": closed, "open_loop": {}, "options": {}, "seed": int(cfg.seed), "status": "ok"}
    (Path(HydraConfig.get().runtime.output_dir) / "metrics.json").write_text(json.dumps(result))
    return value


if __name__ == "__main__":
    main()
