"""Instruction text -> fixed-length word ids by hashing (no vocabulary file, nothing to download), and the
numbers written in it (hashing turns "37.0" into an arbitrary id; a VLM reads the digits, so the numbers are
passed on as values too)."""

from __future__ import annotations

import re
import zlib

import numpy as np

_WORD = re.compile(r"[a-z]+|\d+")
# a signed decimal number; the sign counts only where it does not join two words ("A-3" reads as 3)
_NUMBER = re.compile(r"(?:(?<![\w.])[-+])?(?:\d+(?:\.\d+)?|\.\d+)")


def tokenize(text: str, length: int = 48, vocab: int = 1024) -> np.ndarray:
    """``int64 [length]``: crc32 hash of each lower-cased word into ``1..vocab-1``, 0-padded / truncated."""
    if vocab < 2 or length < 0:
        raise ValueError(
            f"tokenize: vocab must be >= 2 (0 pads) and length >= 0, got vocab={vocab}, length={length}"
        )
    ids = [1 + zlib.crc32(w.encode()) % (vocab - 1) for w in _WORD.findall(text.lower())][:length]
    out = np.zeros(length, dtype=np.int64)
    out[: len(ids)] = ids
    return out


def numbers(text: str, k: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """The first ``k`` numbers written in ``text``, in order: ``(values float32 [k], mask bool [k])``.

    Integers and decimals with an optional sign (``"-37.5"``, ``"+2"``, ``".5"``); a sentence's full stop after a
    number is not a decimal point (``"37.0."`` -> 37.0). Missing entries are 0 with ``mask`` False.
    """
    if k < 0:
        raise ValueError(f"numbers: k must be >= 0, got {k!r}")
    found = [float(m) for m in _NUMBER.findall(text)][:k]
    values = np.zeros(k, np.float32)
    mask = np.zeros(k, bool)
    values[: len(found)] = found
    mask[: len(found)] = True
    return values, mask
