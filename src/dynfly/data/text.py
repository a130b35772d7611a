"""Instruction text -> fixed-length word ids by hashing (no vocabulary file, nothing to download)."""

from __future__ import annotations

import re
import zlib

import numpy as np

_WORD = re.compile(r"[a-z]+|\d+")


def tokenize(text: str, length: int = 48, vocab: int = 1024) -> np.ndarray:
    """``int64 [length]``: crc32 hash of each lower-cased word into ``1..vocab-1``, 0-padded / truncated."""
    ids = [1 + zlib.crc32(w.encode()) % (vocab - 1) for w in _WORD.findall(text.lower())][:length]
    out = np.zeros(length, dtype=np.int64)
    out[: len(ids)] = ids
    return out
