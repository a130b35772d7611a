"""The generated-data cache: reuse on the same config, rebuild on a changed, stale, partial or truncated one."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dynfly.data.cache import ArrayCache, config_hash
from dynfly.sim.source import EmbeddedSource


class Builder:
    def __init__(self):
        self.calls = 0

    def __call__(self):
        self.calls += 1
        return {"a": np.arange(1000.0), "b": np.array(["x", "yz"])}, {"n": 2}


def test_same_config_reuses_changed_config_rebuilds(tmp_path):
    build = Builder()
    first = ArrayCache(tmp_path, {"seed": 0, "n": [1, 2]})
    np.testing.assert_array_equal(first.load_or_build(build)["a"], np.arange(1000.0))
    assert first.built and build.calls == 1
    mtime = first.data_path.stat().st_mtime_ns
    again = ArrayCache(tmp_path, {"n": [1, 2], "seed": 0})  # key order does not matter
    assert again.load_or_build(build)["b"].tolist() == ["x", "yz"]
    assert not again.built and build.calls == 1 and again.data_path.stat().st_mtime_ns == mtime
    other = ArrayCache(tmp_path, {"seed": 1, "n": [1, 2]})
    other.load_or_build(build)
    assert other.built and build.calls == 2 and other.dir != first.dir
    manifest = json.loads(first.manifest_path.read_text())
    assert manifest["config_hash"] == config_hash({"seed": 0, "n": [1, 2]}) and manifest["counts"] == {"n": 2}


@pytest.mark.parametrize("damage", ["truncate", "no_manifest", "stale_manifest", "garbage"])
def test_damaged_cache_is_detected_and_rebuilt(tmp_path, damage):
    build = Builder()
    cache = ArrayCache(tmp_path, {"seed": 0})
    cache.load_or_build(build)
    if damage == "truncate":
        data = cache.data_path.read_bytes()
        cache.data_path.write_bytes(data[: len(data) // 2])
    elif damage == "no_manifest":
        cache.manifest_path.unlink()
    elif damage == "stale_manifest":
        manifest = json.loads(cache.manifest_path.read_text())
        manifest["config_hash"] = "0" * 64
        cache.manifest_path.write_text(json.dumps(manifest))
    else:
        size = cache.data_path.stat().st_size
        cache.data_path.write_bytes(b"\0" * size)  # same size, wrong content
    assert cache.problem() is not None
    fresh = ArrayCache(tmp_path, {"seed": 0})
    np.testing.assert_array_equal(fresh.load_or_build(build)["a"], np.arange(1000.0))
    assert fresh.built and build.calls == 2 and fresh.problem() is None


def test_embedded_source_caches_by_generator_settings(tmp_path):
    small = {
        "n_maps": 2,
        "unseen_maps": 1,
        "map_size": 180.0,
        "path_length": (40.0, 120.0),
        "resolution": 4,
        "episodes": {"train": 2, "val": 1, "test_seen": 1, "unseen_map": 1, "unseen_object": 1},
        "progress": False,
    }
    a = EmbeddedSource(tmp_path, **small)
    ids = [e.episode_id for e in a.episodes("train")]
    assert a.cache.built
    b = EmbeddedSource(
        tmp_path, **small, instruction_length=16
    )  # tokenizer settings are not generator settings
    assert [e.episode_id for e in b.episodes("train")] == ids and not b.cache.built
    np.testing.assert_array_equal(b.episodes("train")[0].depth, a.episodes("train")[0].depth)
    c = EmbeddedSource(tmp_path, **{**small, "resolution": 5})
    assert c.episodes("train")[0].depth.shape[-1] == 5 and c.cache.built
