"""Writes a small OpenUAV-format episode tree (merged_data.json, mark.json, captions, uint8 depth PNGs)."""

from __future__ import annotations

import json
import struct
import zlib
from pathlib import Path

import numpy as np

VIEWS = ("front", "rear", "left", "right", "down")


def write_png(path: Path, gray: np.ndarray, bits: int = 8) -> None:
    """A minimal greyscale PNG of 8 or 16 bits (filter 0 on every row)."""
    h, w = gray.shape
    dtype = np.uint8 if bits == 8 else np.dtype(">u2")
    raw = b"".join(b"\x00" + gray[r].astype(dtype).tobytes() for r in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)
        )

    ihdr = struct.pack(">IIBBBBB", w, h, bits, 0, 0, 0, 0)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")
    )


def write_episode(
    root: Path,
    map_name: str,
    uuid: str,
    positions: np.ndarray,
    quats: np.ndarray,
    target: list[float],
    every: int = 5,
    depth_value: int | dict[str, int] = 255,
    image_size: int = 32,
) -> Path:
    """One episode folder; returns the merged_data.json path relative to ``root``. ``depth_value``: the depth
    code of every view's image outside its top-left quarter, or one per view name."""
    folder = root / map_name / uuid
    folder.mkdir(parents=True, exist_ok=True)
    index = list(range(0, len(positions), every))
    merged = {
        "trajectory": [[0.0] * 6 for _ in index],
        "trajectory_raw": [
            {"position": positions[i].tolist(), "orientation": quats[i].tolist()} for i in index
        ],
        "trajectory_raw_detailed": [
            {"position": p.tolist(), "orientation": q.tolist()} for p, q in zip(positions, quats)
        ],
        "index": index,
        "length": len(index),
        "conversations": [
            {
                "from": "human",
                "value": "<image>\nThere is a target in the left front of uav. "
                "The target is at a yaw angle of -37.5 degrees from you. A red car.",
            },
            {"from": "gpt", "value": ""},
        ],
    }
    (folder / "merged_data.json").write_text(json.dumps(merged))
    mark = {"object_name": "SM_Car12", "target": {"position": target, "rotation": [0, 0]}, "end": target}
    (folder / "mark.json").write_text(json.dumps(mark))
    (folder / "object_description.json").write_text(json.dumps(["A red car.", "A small red car."]))
    for i in index:
        for v in VIEWS:
            value = depth_value[v] if isinstance(depth_value, dict) else depth_value
            img = np.full((image_size, image_size), value, np.uint8)
            img[: image_size // 2, : image_size // 2] = 51  # 20 m in the top-left quarter
            write_png(folder / f"{v}camera_depth" / f"{i:06d}.png", img)
    return folder.relative_to(root) / "merged_data.json"


def straight(n: int, start: np.ndarray, step: np.ndarray, quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pos = start[None, :] + np.arange(n)[:, None] * step[None, :]
    return pos.astype(np.float64), np.repeat(np.asarray(quat, np.float64)[None, :], n, axis=0)
