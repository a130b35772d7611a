"""The OpenUAV reader by value: the target's source, the reference path's length and difficulty, samples at an
episode's end and odometry from its first image frame, the naming schemes of the views, and split entries that
are interleaved, negative or out of range (each named by its own split file)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from openuav_tree import VIEWS, straight, write_episode, write_png
from test_openuav import _break
from test_openuav_episode_values import MERGED, _one_episode
from test_openuav_splits import _episode, _split

from dynfly.data import schema
from dynfly.data.openuav import OpenUAVFormatError, OpenUAVSource

LEVEL = [0.0, 0.0, 0.0, 1.0]  # heading north


def _north_episode(root: Path, n: int, step: list[float], frames: list[int]) -> OpenUAVSource:
    """NewYorkCity/a: ``n`` log frames from (0, 0, -10) by ``step`` each, heading north, an image every 5th;
    training entries at ``frames``; nothing held out."""
    positions, quats = straight(n, np.array([0, 0, -10.0]), np.array(step), LEVEL)
    rel = write_episode(root, "NewYorkCity", "a", positions, quats, positions[-1].tolist())
    _split(root, "trainset.json", [(rel, f) for f in frames])
    return OpenUAVSource(root, strict=True, load_depth=False, val_holdout=0.0)


def test_the_target_is_marks_target_position_not_its_end(tmp_path: Path) -> None:
    """mark.json's ``end`` (the trajectory's end) differs from ``target.position`` (the object): the episode's
    target must be the object's position."""
    root = _one_episode(tmp_path, [0])
    _break(root, "NewYorkCity/a/mark.json", lambda d: d.__setitem__("end", [31.0, 2.0, -9.0]))
    (ep,) = OpenUAVSource(root, strict=True, val_holdout=0.0).episodes("train")
    np.testing.assert_array_equal(ep.target_position, [30.0, 0.0, -10.0])


@pytest.mark.parametrize(
    ("n", "length", "difficulty"),
    [
        (51, 250.0, "easy"),  # 50 steps of |(3, 4, 0)| = 5 m: exactly the 250 m bound is easy
        (52, 255.0, "hard"),  # the last log frame (51) has no image but is on the path: 255 m
    ],
)
def test_the_path_length_is_euclidean_over_every_log_frame(
    tmp_path: Path, n: int, length: float, difficulty: str
) -> None:
    """Episode.length sums |dp| (not |dx| + |dy| + |dz|, 350 m for the first) over trajectory_raw_detailed (not
    over the image frames only, 250 m for the second); <= 250 m is easy."""
    (ep,) = _north_episode(tmp_path, n, [3.0, 4.0, 0.0], [0]).episodes("train")
    assert ep.image_index.tolist() == list(range(0, 51, 5))
    assert ep.length == pytest.approx(length, abs=1e-9)
    assert ep.difficulty == difficulty


def test_waypoints_past_the_path_end_repeat_its_last_point(tmp_path: Path) -> None:
    """At image frame 5 (log 25 of 31, heading north 1 m a frame) the next 7 waypoints are logs 26..30 and then the
    last point again: 1..5 m ahead, then 5, 5 (not a wrap-around to the path's start)."""
    sample = _north_episode(tmp_path, 31, [1.0, 0.0, 0.0], [5]).dataset("train", 7, 4)[0]
    ahead = [1.0, 2.0, 3.0, 4.0, 5.0, 5.0, 5.0]
    np.testing.assert_allclose(sample[schema.WAYPOINTS], np.stack([ahead, np.zeros(7), np.zeros(7)], -1))
    np.testing.assert_allclose(sample[schema.TARGET], [5.0, 0.0, 0.0])


def test_odometry_starts_at_the_first_image_frame_not_log_frame_zero(tmp_path: Path) -> None:
    """With images at log frames 2, 7, 12, ... the odometry origin is log frame 2: image frame 1 (log 7) is 5 m
    ahead of it (7 m from log frame 0)."""
    src = _north_episode(tmp_path, 31, [1.0, 0.0, 0.0], [0, 1])
    index = list(range(2, 31, 5))
    _break(tmp_path, MERGED, lambda d: d.update(index=index, length=len(index)))
    data = src.dataset("train", 7, 4)
    np.testing.assert_allclose(data[0][schema.ODOMETRY], [0.0, 0.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(data[1][schema.ODOMETRY], [5.0, 0.0, 0.0, 0.0], atol=1e-6)


def test_a_length_below_the_index_count_is_named(tmp_path: Path) -> None:
    """``length`` must equal len(index): a smaller one (3 of 7) is an error naming the file and field too."""
    root = _one_episode(tmp_path, [0])
    _break(root, MERGED, lambda d: d.__setitem__("length", 3))
    src = OpenUAVSource(root, val_holdout=0.0)
    assert len(src.dataset("train", 7, 4)) == 0
    assert [(s.file, s.field, s.reason) for s in src.skipped] == [
        (str(root / MERGED), "length", "3 != len(index) = 7")
    ]


def test_a_folder_with_every_log_frames_image_is_read_by_log_index(tmp_path: Path) -> None:
    """Each view folder holds an image of every log frame (000000..000030, code 100 + log index): image frame f
    (log 5 f) must read 0000{5 f}.png, not the frame-number name 00000f.png that exists as well."""
    root = _one_episode(tmp_path, [0, 1, 2])
    for view in VIEWS:
        for log in range(31):
            write_png(root / f"NewYorkCity/a/{view}camera_depth/{log:06d}.png", np.full((32, 32), 100 + log))
    data = OpenUAVSource(root, strict=True, val_holdout=0.0).dataset("train", 7, 4)
    for f in range(3):
        np.testing.assert_allclose(data[f][schema.DEPTH], (100 + 5 * f) / 2.55, rtol=1e-6)


def test_interleaved_entries_keep_their_own_episode(tmp_path: Path) -> None:
    """Entries a:0, b:0, a:1 (a split file need not group an episode's entries): the third is episode a's."""
    a = _episode(tmp_path, "NewYorkCity", "a")
    b = _episode(tmp_path, "NewYorkCity", "b", n=21)
    _split(tmp_path, "trainset.json", [(a, 0), (b, 0), (a, 1)])
    data = OpenUAVSource(tmp_path, strict=True, val_holdout=0.0).dataset("train", 7, 4)
    assert [e.episode_id for e in data.episodes] == ["NewYorkCity/a", "NewYorkCity/b"]
    assert data.frames == [(0, 0), (1, 0), (0, 1)]
    assert [int(data[i][schema.EPISODE]) for i in range(3)] == [0, 1, 0]


def test_a_negative_frame_is_named_not_read_as_the_last(tmp_path: Path) -> None:
    """Frame -1 would index the episode's last image frame: it must be skipped, named by its entry."""
    root = _one_episode(tmp_path, [-1, 0])
    src = OpenUAVSource(root, val_holdout=0.0)
    assert src.dataset("train", 7, 4).frames == [(0, 0)]
    assert [(s.file, s.field, s.reason) for s in src.skipped] == [
        (str(root / "trainset.json"), "[0].frame", "expected an int >= 0, got -1")
    ]


def test_an_out_of_range_frame_of_a_held_out_episode_names_the_training_file(tmp_path: Path) -> None:
    """A held-out ``val`` entry comes from trainset.json: its out-of-range frame must name that file (not a
    ``None`` file for the null ``split_files.val``)."""
    a, b = _episode(tmp_path, "NewYorkCity", "a"), _episode(tmp_path, "NewYorkCity", "b")
    _split(tmp_path, "trainset.json", [(a, 0), (a, 7), (b, 0)])
    src = OpenUAVSource(tmp_path, val_holdout=0.75)  # holds out a (see test_openuav_splits)
    assert [e.episode_id for e in src.episodes("val")] == ["NewYorkCity/a"]
    assert [(s.file, s.field) for s in src.skipped] == [
        (str(tmp_path / "trainset.json"), "frame of NewYorkCity/a/merged_data.json")
    ]
    with pytest.raises(OpenUAVFormatError, match=r"trainset\.json: field 'frame of NewYorkCity/a/"):
        OpenUAVSource(tmp_path, strict=True, val_holdout=0.75).dataset("val", 7, 4)


def test_a_hold_out_with_no_readable_training_entry_says_so(tmp_path: Path) -> None:
    """Every trainset.json entry malformed (a string frame): the validation hold-out does not ask to raise
    ``val_holdout`` (it could hold out nothing however large) but says no training entry could be read."""
    a = _episode(tmp_path, "NewYorkCity", "a")
    (tmp_path / "trainset.json").write_text(f'[{{"json": "{a}", "frame": "0"}}]')
    with pytest.raises(
        ValueError, match=r"val_holdout=0\.05: nothing to hold out, none of the 1 training entries"
    ):
        OpenUAVSource(tmp_path).episodes("val")


def test_a_view_grown_along_one_side_is_area_averaged_along_the_other() -> None:
    """4 x 2 -> 2 x 4: rows averaged in pairs (shrinking), columns repeated (growing)."""
    from dynfly.data.openuav_episode import resize_area

    view = np.array([[[0, 100], [20, 120], [40, 140], [60, 160]]], np.uint8)
    np.testing.assert_array_equal(resize_area(view, (2, 4)), [[[10, 10, 110, 110], [50, 50, 150, 150]]])
    np.testing.assert_array_equal(resize_area(view, (8, 4))[0, ::2], np.repeat(view[0], 2, axis=1))
