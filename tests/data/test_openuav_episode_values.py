"""One OpenUAV episode folder by value: the checks of ``index``, quaternions normalised before use, and depth views
resized as documented (nearest when upsampling, area averaging when downsampling)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from openuav_tree import VIEWS, straight, write_episode, write_png

from dynfly.data import schema
from dynfly.data.openuav import OpenUAVFormatError, OpenUAVSource

YAW90 = [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]
MERGED = "NewYorkCity/a/merged_data.json"


def _yaw_quat(degrees: float) -> np.ndarray:
    half = math.radians(degrees) / 2
    return np.array([0.0, 0.0, math.sin(half), math.cos(half)])


def _direction(degrees: float) -> np.ndarray:
    """The world (NED) unit vector of heading ``degrees`` (0 = north, 90 = east)."""
    return np.array([math.cos(math.radians(degrees)), math.sin(math.radians(degrees)), 0.0])


def _one_episode(root: Path, frames: list[int], **kwargs: object) -> Path:
    """NewYorkCity/a, 31 log frames 1 m apart (images at 0, 5, ..., 30), with split entries at ``frames``."""
    positions, quats = straight(31, np.array([0, 0, -10.0]), np.array([1.0, 0, 0]), YAW90)
    rel = write_episode(root, "NewYorkCity", "a", positions, quats, [30, 0, -10], **kwargs)
    (root / "trainset.json").write_text(json.dumps([{"json": str(rel), "frame": f} for f in frames]))
    return root


# ---------------------------------------------------------------------------------------------- index
@pytest.mark.parametrize(
    "index",
    [
        [0, 5, 5],  # a duplicated frame
        [0, 5, 31],  # one past the last of the 31 log frames
        [0, 10, 5],  # decreasing
        [-1, 5],
    ],
)
def test_a_bad_index_names_the_file_and_field(tmp_path: Path, index: list[int]) -> None:
    """A duplicated frame ([0, 5, 5]: two samples of one pose) or one at the log's length (read past its end)
    passed the check; each must be an error naming merged_data.json and the field 'index', a skip when not
    strict."""
    root = _one_episode(tmp_path, [0])
    merged = root / MERGED
    data = json.loads(merged.read_text())
    data["index"], data["length"] = index, len(index)
    merged.write_text(json.dumps(data))
    message = rf"must increase within \[0, 31\) log frames, got {re.escape(str(index))}"
    with pytest.raises(
        OpenUAVFormatError, match=rf"NewYorkCity/a/merged_data\.json: field 'index': {message}"
    ):
        OpenUAVSource(root, strict=True, val_holdout=0.0).dataset("train", 7, 4)
    src = OpenUAVSource(root, val_holdout=0.0)
    assert len(src.dataset("train", 7, 4)) == 0
    assert [(s.file, s.field) for s in src.skipped] == [(str(merged), "index")]


def test_an_index_ending_at_the_last_log_frame_is_read(tmp_path: Path) -> None:
    """The bound is the log's length: its last frame (30 of 31) is a valid image frame."""
    root = _one_episode(tmp_path, [0, 1])
    (ep,) = OpenUAVSource(root, strict=True, val_holdout=0.0).episodes("train")
    assert ep.image_index.tolist() == [0, 5, 10, 15, 20, 25, 30]


# ---------------------------------------------------------------------------------------------- quaternions
def _turning_episode(root: Path, scale: float) -> OpenUAVSource:
    """Log frames 0..20 1 m apart heading 30 degrees, then 21..40 heading 60 degrees, each facing its way, the
    quaternions multiplied by ``scale``; images at 0, 5, ..., 40 (9 frames), samples at image frames 0..7."""
    k = np.arange(41)[:, None]
    positions = np.where(k <= 20, k * _direction(30), 20 * _direction(30) + (k - 20) * _direction(60))
    positions = positions + np.array([0.0, 0.0, -10.0])
    quats = np.where(k <= 20, _yaw_quat(30), _yaw_quat(60)) * scale
    rel = write_episode(root, "NewYorkCity", "a", positions, quats, positions[-1].tolist())
    (root / "trainset.json").write_text(json.dumps([{"json": str(rel), "frame": f} for f in range(8)]))
    return OpenUAVSource(root, strict=True, val_holdout=0.0)


def test_quaternions_of_norm_two_give_the_unit_quaternions_samples(tmp_path: Path) -> None:
    """Without normalising, a quaternion of norm 2 gave a wrong yaw (odometry) and pose: every sample key must
    equal that of the unit quaternions, and the hand-computed body-frame values, for yaws 30 and 60 degrees."""
    unit = _turning_episode(tmp_path / "unit", 1.0)
    scaled = _turning_episode(tmp_path / "scaled", 2.0)
    (ep,) = scaled.episodes("train")
    np.testing.assert_allclose(np.linalg.norm(ep.orientation, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(ep.orientation[0], _yaw_quat(30), atol=1e-12)
    a, b = unit.dataset("train", 7, 4), scaled.dataset("train", 7, 4)
    for i in range(len(a)):
        assert a[i].keys() == b[i].keys()
        for key in a[i]:
            np.testing.assert_allclose(b[i][key], a[i][key], atol=1e-6, err_msg=f"sample {i}: {key}")
    ahead = np.stack([np.arange(1.0, 8.0), np.zeros(7), np.zeros(7)], axis=-1)  # 1..7 m straight ahead
    np.testing.assert_allclose(b[0][schema.WAYPOINTS], ahead, atol=1e-6)
    # at the corner (log 20, still facing 30): the path turns 30 degrees right, to (cos 30, sin 30) per metre
    np.testing.assert_allclose(
        b[4][schema.WAYPOINTS], np.arange(1.0, 8.0)[:, None] * _direction(30), atol=1e-6
    )
    later = b[5]  # log 25: 20 m at 30 degrees, 5 m at 60; facing 60
    np.testing.assert_allclose(later[schema.WAYPOINTS], ahead, atol=1e-6)
    expected_odometry = [20 + 5 * math.cos(math.radians(30)), 2.5, 0.0, math.radians(30)]
    np.testing.assert_allclose(later[schema.ODOMETRY], expected_odometry, atol=1e-5)
    position = 20 * _direction(30) + 5 * _direction(60) + np.array([0.0, 0.0, -10.0])
    np.testing.assert_allclose(later[schema.POSE], [*position, *_yaw_quat(60)], atol=1e-5)


# ---------------------------------------------------------------------------------------------- depth resizing
def _depth_tree(root: Path, image: np.ndarray) -> Path:
    """An episode whose every depth PNG is ``image + 10 * view number`` (uint8 codes)."""
    _one_episode(root, [0], image_size=image.shape[0])
    for png in sorted(root.glob("NewYorkCity/a/*camera_depth/*.png")):
        view = VIEWS.index(png.parent.name.removesuffix("camera_depth"))
        write_png(png, (image + 10 * view).astype(np.uint8))
    return root


SMALL = np.array([[10, 20], [30, 40]])
FOUR = np.arange(16).reshape(4, 4) * 10


@pytest.mark.parametrize(
    ("image", "view_size", "expected"),
    [
        (SMALL, 4, np.repeat(np.repeat(SMALL, 2, axis=0), 2, axis=1)),
        # not a whole factor: nearest takes source rows / columns floor(i * 2 / 3) = 0, 0, 1; no blend of 10 and 30
        (SMALL, 3, SMALL[[0, 0, 1]][:, [0, 0, 1]]),
        (SMALL, [3, 4], SMALL[[0, 0, 1]][:, [0, 0, 1, 1]]),
        (SMALL, 2, SMALL),  # the size already: unchanged
        # downsampling averages each 2 x 2 block: (0 + 10 + 40 + 50) / 4 = 25, ...
        (FOUR, 2, np.array([[25, 45], [105, 125]])),
    ],
)
def test_depth_views_are_resized_nearest_up_and_by_area_down(
    tmp_path: Path, image: np.ndarray, view_size: int | list[int], expected: np.ndarray
) -> None:
    """Upsampling by area averaging blurred depth edges (a 2 x 2 view to 3 x 3 gained a row of 20 between 10 and
    30): up, every value must be one of the image's own (nearest); down, the 2 x 2 block means."""
    root = _depth_tree(tmp_path, image)
    depth = OpenUAVSource(root, strict=True, view_size=view_size, val_holdout=0.0).dataset("train", 7, 4)[0][
        schema.DEPTH
    ]
    codes = np.stack([expected + 10 * v for v in range(len(VIEWS))])
    assert depth.shape == codes.shape
    np.testing.assert_allclose(depth, codes / 2.55, rtol=1e-6)
