"""Which episodes a data fraction keeps and which validation holds out: by a hash stable across runs and machines,
25% inside 50%, held-out episodes from the other end of the same ranking, whatever order the ids come in."""

from __future__ import annotations

import random
import zlib

import pytest

from dynfly.data.source import held_out, keep_fraction

IDS = [f"ep{i}" for i in range(8)]


def test_the_kept_and_held_out_episodes_by_hand() -> None:
    # crc32 order of ep0..ep7: ep3, ep7, ep2, ep6, ... ep5, ep1 (the same on every machine)
    assert keep_fraction(IDS, 0.25) == {"ep3", "ep7"}
    assert keep_fraction(IDS, 0.5) == {"ep2", "ep3", "ep6", "ep7"}
    assert held_out(IDS, 0.25) == {"ep1", "ep5"}
    assert keep_fraction(IDS, 1.0) == set(IDS) and held_out(IDS, 0.0) == set()


@pytest.mark.parametrize("n", [1, 2, 7, 40, 333])
def test_fractions_follow_one_crc32_ranking_whatever_the_order(n: int) -> None:
    ids = [f"Map{i % 3}/{i:05d}" for i in range(n)]
    ranked = sorted(ids, key=lambda e: (zlib.crc32(e.encode()), e))
    shuffled = random.Random(n).sample(ids, n)
    for fraction in (0.1, 0.25, 0.5, 1.0):
        kept = keep_fraction(shuffled, fraction)
        assert kept == set(ranked[: max(1, round(fraction * n))])
        assert fraction == 1.0 or kept <= keep_fraction(ids, min(1.0, 2 * fraction))  # smaller inside larger
    for fraction in (0.05, 0.25, 0.5):
        held = held_out(shuffled, fraction)
        k = min(round(fraction * n), n - 1)  # one episode always stays for training
        assert held == (set(ranked[n - k :]) if k else set())
