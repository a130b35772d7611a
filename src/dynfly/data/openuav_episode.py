"""One OpenUAV (TravelUAV) episode folder, ``<root>/<Map>/<uuid>/``, read into an :class:`~dynfly.data.episode.Episode`.

Files read:

- ``merged_data.json``: ``trajectory_raw_detailed`` (every log frame: ``position [x, y, z]`` world NED metres,
  ``orientation [qx, qy, qz, qw]``) is the reference path; ``index`` lists the log frames that have images (one
  image frame every ~5 log frames); ``length`` (optional) must equal ``len(index)``; ``conversations[0].value`` is
  the instruction (a leading ``<image>`` tag is dropped). The samples' ``ODOMETRY`` (the pose relative to the first
  image frame, in its body frame, as in the file's ``trajectory`` rows) is computed from ``trajectory_raw_detailed``
  at the ``index`` frames, and ``INSTRUCTION_NUMBERS`` are parsed from the instruction (e.g. the yaw angle to the
  trajectory end), both by :func:`~dynfly.data.episode.make_sample`.
- ``mark.json``: ``target.position [x, y, z]`` (the target object, world) and ``object_name``.
- ``object_description.json`` (optional): a list of caption strings (kept in ``Episode.extras["descriptions"]``).
- ``<view>camera_depth/NNNNNN.png`` (``view`` in front, rear, left, right, down): uint8 depth, metres = value / 2.55,
  named by the log-frame index (or, failing that, by the image-frame number); resized to ``view_size`` by area
  averaging. RGB (``<view>camera/NNNNNN.png``) only with ``load_rgb`` (kept in ``Episode.extras["rgb"]``
  ``[F, V, h, w, 3]`` uint8; the sample schema has no RGB key).

Every record that cannot be read is an :class:`OpenUAVFormatError` naming the file, the field (by its path in the
file, e.g. ``trajectory_raw_detailed[2].position``) and the offending value.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from dynfly.data import schema
from dynfly.data.episode import Episode
from dynfly.errors import DataError

VIEW_FOLDERS: dict[str, str] = {v: f"{v}camera" for v in schema.VIEWS}
#: the largest world coordinate accepted, metres: the benchmark's maps span kilometres, and a value past float32's
#: range (~3.4e38) would become inf only later, in a training batch
POSITION_BOUND_M = 1e6
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


class OpenUAVFormatError(DataError):
    """A record of the OpenUAV tree that cannot be read: names the file, the field and the offending value."""

    def __init__(self, file: str | Path, field: str, reason: str) -> None:
        self.file, self.field, self.reason = str(file), field, reason
        super().__init__(f"{self.file}: field {field!r}: {reason}")


@dataclass(frozen=True)
class SkippedRecord:
    """One record left out: the file, the field and why."""

    file: str
    field: str
    reason: str


def read_episode(
    merged: Path, load_depth: bool = True, load_rgb: bool = False, view_size: tuple[int, int] = (16, 16)
) -> Episode:
    """The episode whose ``merged_data.json`` is ``merged``, with its folder's ``mark.json``, captions and views
    (depth ``[F, V, h, w]`` with ``load_depth``, RGB with ``load_rgb``, each resized to ``view_size``)."""
    folder = merged.parent
    data = read_json(merged, "merged_data")
    reference, orientation = _reference_path(data, merged)
    image_index = _image_index(data, merged, len(reference))
    instruction = _instruction(data, merged)
    target, object_name = _target(folder / "mark.json")
    extras: dict[str, Any] = {"descriptions": _descriptions(folder), "object_name": object_name}
    depth = read_views(folder, image_index, "_depth", True, view_size) if load_depth else None
    if load_rgb:
        extras["rgb"] = read_views(folder, image_index, "", False, view_size)
    return Episode(
        episode_id=f"{folder.parent.name}/{folder.name}",
        map_name=folder.parent.name,
        instruction=instruction,
        object_category=_category(object_name),
        target_position=target,
        reference=reference,
        orientation=orientation,
        image_index=image_index,
        depth=depth,
        semantic=None,
        source=str(merged),
        extras=extras,
    )


def _reference_path(data: Any, merged: Path) -> tuple[np.ndarray, np.ndarray]:
    """``trajectory_raw_detailed`` as positions ``[G, 3]`` (world NED, metres) and unit quaternions ``[G, 4]``."""
    raw = json_field(data, "trajectory_raw_detailed", merged)
    if not isinstance(raw, list) or len(raw) < 2:
        raise OpenUAVFormatError(merged, "trajectory_raw_detailed", "expected a list of >= 2 poses")

    def column(key: str, n: int, bound: float | None) -> np.ndarray:
        at = "trajectory_raw_detailed[{}]"
        return np.stack(
            [
                json_vector(
                    json_field(p, key, merged, at.format(i)), n, merged, f"{at.format(i)}.{key}", bound
                )
                for i, p in enumerate(raw)
            ]
        )

    reference = column("position", 3, POSITION_BOUND_M)
    orientation = column("orientation", 4, None)
    norms = np.linalg.norm(orientation, axis=1)
    unusable = (norms < 1e-6) | ~np.isfinite(norms)
    if unusable.any():
        i = int(np.argmax(unusable))
        what = "zero quaternion" if norms[i] < 1e-6 else "quaternion too large to normalise"
        raise OpenUAVFormatError(merged, f"trajectory_raw_detailed[{i}].orientation", what)
    return reference, orientation / norms[:, None]


def _image_index(data: Any, merged: Path, n_log: int) -> np.ndarray:
    """``index``: the log frames with images, ``int64 [F]``, increasing within ``[0, n_log)``."""
    index = json_field(data, "index", merged)
    if (
        not isinstance(index, list)
        or not index
        or not all(isinstance(i, int) and not isinstance(i, bool) for i in index)
    ):
        raise OpenUAVFormatError(merged, "index", f"expected a non-empty list of ints, got {str(index)[:60]}")
    image_index = np.asarray(index, dtype=np.int64)
    if image_index.min() < 0 or image_index.max() >= n_log or (np.diff(image_index) <= 0).any():
        raise OpenUAVFormatError(
            merged, "index", f"must increase within [0, {n_log}) log frames, got {str(index)[:60]}"
        )
    if "length" in data and data["length"] != len(index):
        raise OpenUAVFormatError(merged, "length", f"{data['length']!r} != len(index) = {len(index)}")
    return image_index


def _instruction(data: Any, merged: Path) -> str:
    """``conversations[0].value`` without its ``<image>`` tag."""
    conv = json_field(data, "conversations", merged)
    if not isinstance(conv, list) or not conv or not isinstance(conv[0], dict):
        raise OpenUAVFormatError(merged, "conversations", "expected a non-empty list of messages")
    instruction = json_field(conv[0], "value", merged, "conversations[0]")
    if not isinstance(instruction, str):
        raise OpenUAVFormatError(merged, "conversations[0].value", f"expected a string, got {instruction!r}")
    return instruction.replace("<image>", " ").strip()


def _target(mark_path: Path) -> tuple[np.ndarray, str]:
    """``mark.json``'s ``target.position`` ``[3]`` (world NED, metres) and ``object_name`` (``""`` when absent)."""
    mark = read_json(mark_path, "mark")
    target = json_vector(
        json_field(json_field(mark, "target", mark_path), "position", mark_path, "target"),
        3,
        mark_path,
        "target.position",
        POSITION_BOUND_M,
    )
    object_name = mark.get("object_name", "")
    if not isinstance(object_name, str):
        raise OpenUAVFormatError(mark_path, "object_name", f"expected a string, got {object_name!r}")
    return target, object_name


def _descriptions(folder: Path) -> list[str]:
    """The captions of ``object_description.json`` (none without the file)."""
    desc_path = folder / "object_description.json"
    if not desc_path.exists():
        return []
    desc = read_json(desc_path, "object_description")
    if not isinstance(desc, list) or not all(isinstance(d, str) for d in desc):
        raise OpenUAVFormatError(desc_path, "object_description", "expected a list of caption strings")
    return desc


def _category(object_name: str) -> str:
    """``"SM_Woman44"`` -> ``"woman"``: the asset name without its ``SM_`` prefix and trailing digits."""
    name = object_name.removeprefix("SM_").rstrip("0123456789_")
    return name.lower() or "object"


# ---------------------------------------------------------------------------------------------- views
def read_views(
    folder: Path, image_index: np.ndarray, suffix: str, gray: bool, view_size: tuple[int, int]
) -> np.ndarray:
    """``uint8 [F, V, h, w]`` (gray) or ``[F, V, h, w, 3]`` of every image frame and view, at ``view_size``."""
    files = {
        view: view_files(folder / f"{VIEW_FOLDERS[view]}{suffix}", image_index, view) for view in schema.VIEWS
    }
    frames = []
    for f in range(len(image_index)):
        views = []
        for view in schema.VIEWS:
            path = files[view][f]
            try:
                img = read_png(path)
            except Exception as exc:  # any decoder failure names the file
                raise OpenUAVFormatError(
                    path, f"{view} image of frame {f}", f"unreadable png ({exc})"
                ) from exc
            if gray:
                img = img if img.ndim == 2 else img[..., 0]
            else:
                img = np.repeat(img[..., None], 3, -1) if img.ndim == 2 else img[..., :3]
            views.append(img)
        shapes = {v.shape for v in views}
        if len(shapes) != 1:
            raise OpenUAVFormatError(
                folder, f"images of frame {f}", f"views differ in size: {sorted(shapes)}"
            )
        frames.append(resize_area(np.stack(views), view_size))
    return np.stack(frames)


def read_png(path: Path) -> np.ndarray:
    """An 8-bit PNG as ``uint8`` ``[H, W]`` (grey) or ``[H, W, C]``; another bit depth is a ``ValueError`` (a
    16-bit depth image read as 8-bit would be silently divided by 257)."""
    from matplotlib import image

    with open(path, "rb") as fh:
        head = fh.read(25)
    if len(head) == 25 and head[:8] == PNG_SIGNATURE and head[12:16] == b"IHDR" and head[24] != 8:
        raise ValueError(f"a {head[24]}-bit png; the benchmark's images are 8-bit")
    arr = image.imread(path, format="png")
    if arr.dtype != np.uint8:  # matplotlib returns 8-bit PNGs as float in [0, 1]
        arr = np.round(np.asarray(arr, dtype=np.float64) * 255.0).astype(np.uint8)
    return arr


def view_files(folder: Path, image_index: np.ndarray, view: str) -> list[Path]:
    """The PNG of each image frame in ``view``'s ``folder``, named either by log index (``000005.png`` for the
    frame at log index 5) or by image-frame number (``000001.png``), one scheme for the whole folder: the log
    index where every such file is there, else the frame number where every such file is; a per-file choice would
    give a frame another frame's image (frame 1 at log 5 reading frame 5's ``000005.png``)."""
    for names in ([int(i) for i in image_index], range(len(image_index))):
        paths = [folder / f"{n:06d}.png" for n in names]
        if all(p.is_file() for p in paths):
            return paths
    by_log = [folder / f"{int(i):06d}.png" for i in image_index]
    f = next(f for f, p in enumerate(by_log) if not p.is_file())
    raise OpenUAVFormatError(
        by_log[f],
        f"{view} image of frame {f}",
        "file not found (nor are the folder's images named by frame number)",
    )


def resize_area(views: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """``uint8 [N, H, W]`` or ``[N, H, W, C]`` -> the same at ``size``: area averaging along a side that shrinks,
    nearest along one that grows."""
    if views.shape[1:3] == tuple(size):
        return views
    x = torch.from_numpy(views.astype(np.float32))
    x = x.unsqueeze(1) if x.dim() == 3 else x.permute(0, 3, 1, 2)
    height, width = x.shape[-2:]
    if size[0] > height or size[1] > width:  # nearest along the growing sides first (the others kept)
        x = F.interpolate(x, size=(max(size[0], height), max(size[1], width)), mode="nearest")
    if tuple(x.shape[-2:]) != tuple(size):
        x = F.adaptive_avg_pool2d(x, size)
    x = x[:, 0] if views.ndim == 3 else x.permute(0, 2, 3, 1)
    return x.round().clamp(0, 255).to(torch.uint8).numpy()


# ---------------------------------------------------------------------------------------------- records
def json_vector(value: Any, n: int, file: Path, field: str, bound: float | None = None) -> np.ndarray:
    """``value`` as ``float64 [n]``: a list of ``n`` finite JSON numbers (not strings, booleans or lists), each
    of magnitude <= ``bound`` where one is given."""
    if not isinstance(value, list | tuple) or len(value) != n:
        got = f"length {len(value)}" if isinstance(value, list | tuple) else type(value).__name__
        raise OpenUAVFormatError(file, field, f"expected a list of {n} numbers, got {got}: {str(value)[:60]}")
    if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        raise OpenUAVFormatError(file, field, f"not numbers: {str(value)[:60]}")
    out = np.asarray(value, dtype=np.float64)
    if not np.isfinite(out).all():
        raise OpenUAVFormatError(file, field, f"not finite: {value}")
    if bound is not None and (np.abs(out) > bound).any():
        raise OpenUAVFormatError(file, field, f"{value}: beyond {bound:g} in magnitude")
    return out


def read_json(path: Path, what: str) -> Any:
    """``path`` parsed as JSON; ``what`` names it in the error of a missing or malformed file."""
    if not path.is_file():
        raise OpenUAVFormatError(path, what, "file not found")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise OpenUAVFormatError(path, what, f"bad json ({exc})") from exc


def json_field(data: Any, key: str, file: Path, at: str = "") -> Any:
    """``data[key]``; an error names the field by its path in the file (``at``: the path of ``data`` itself, e.g.
    ``target`` or ``conversations[0]``) and says whether ``data`` lacks it or is not an object at all."""
    field = f"{at}.{key}" if at else key
    if not isinstance(data, dict):
        raise OpenUAVFormatError(
            file, at or field, f"expected an object with {key!r}, got {str(data)[:60]!r}"
        )
    if key not in data:
        raise OpenUAVFormatError(file, field, "missing")
    return data[key]
