"""The OpenUAV loader on a small tree written in the documented format: frames, depth, splits, bad records."""

from __future__ import annotations

import json
import logging
import math

import numpy as np
import pytest
from openuav_tree import straight, write_episode, write_png

from dynfly.data import schema
from dynfly.data.datamodule import DynflyDataModule
from dynfly.data.openuav import OpenUAVFormatError, OpenUAVSource
from dynfly.errors import ConfigError

YAW90 = [0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)]  # heading east
LEVEL = [0.0, 0.0, 0.0, 1.0]


@pytest.fixture()
def tree(tmp_path):
    # drone heading east (yaw 90) flying north: the path runs to its left
    north = write_episode(
        tmp_path,
        "NewYorkCity",
        "a",
        *straight(31, np.array([0, 0, -10.0]), np.array([1.0, 0, 0]), YAW90),
        [30, 0, -10],
    )
    long = write_episode(
        tmp_path,
        "Carla_Town03",
        "b",
        *straight(301, np.array([0, 0, -5.0]), np.array([0, 1.0, 0]), LEVEL),
        [0, 300, -5],
        every=50,
    )
    obj = write_episode(
        tmp_path,
        "BrushifyUrban",
        "c",
        *straight(21, np.array([0, 0, -5.0]), np.array([0, 0, -1.0]), LEVEL),
        [0, 0, -25],
    )
    (tmp_path / "trainset.json").write_text(json.dumps([{"json": str(north), "frame": f} for f in range(6)]))
    (tmp_path / "seen_valset.json").write_text(json.dumps([{"json": str(north), "frame": 0}]))
    unseen = [
        {"json": str(long), "frame": 0},
        {"json": str(long), "frame": 2},
        {"json": str(obj), "frame": 1},
    ]
    (tmp_path / "unseen_valset.json").write_text(json.dumps(unseen))
    return tmp_path


def test_yaw_90_puts_north_on_the_left(tree):
    src = OpenUAVSource(tree)
    sample = src.dataset("train", horizon=7, history=4)[0]
    # world point 1..7 m north of a drone facing east -> body y = -1..-7 (left), x = 0, z = 0
    expected = np.stack([np.zeros(7), -np.arange(1, 8), np.zeros(7)], axis=-1)
    np.testing.assert_allclose(sample[schema.WAYPOINTS], expected, atol=1e-6)
    np.testing.assert_allclose(sample[schema.TARGET], expected[4], atol=1e-6)
    np.testing.assert_allclose(sample[schema.POSE], [0, 0, -10, *YAW90], atol=1e-6)
    later = src.dataset("train", horizon=7, history=4)[2]  # image frame 2 = log frame 10
    # past positions (image frames 0 and 1: 10 m and 5 m south) lie to the right: body y = +10, +5
    np.testing.assert_allclose(later[schema.HISTORY][-2:], [[0, 10, 0], [0, 5, 0]], atol=1e-6)
    assert later[schema.HISTORY_MASK].tolist() == [False, False, True, True]
    # odometry from trajectory_raw_detailed: 10 m north of the first image frame, whose nose points east -> left
    np.testing.assert_allclose(sample[schema.ODOMETRY], [0, 0, 0, 0], atol=1e-6)
    np.testing.assert_allclose(later[schema.ODOMETRY], [0, -10, 0, 0], atol=1e-6)
    np.testing.assert_allclose(later[schema.INSTRUCTION_NUMBERS], [-37.5, 0, 0, 0])
    assert later[schema.INSTRUCTION_NUMBERS_MASK].tolist() == [True, False, False, False]


def test_depth_pngs_are_metres_and_resized(tree):
    sample = OpenUAVSource(tree, view_size=16).dataset("train", 7, 4)[0]
    depth = sample[schema.DEPTH]
    assert depth.shape == (5, 16, 16) and sample[schema.SEMANTIC].shape == (5, 16, 16)
    np.testing.assert_allclose(depth[:, :8, :8], 51 / 2.55, rtol=1e-6)  # 20 m quarter
    np.testing.assert_allclose(depth[:, 8:, 8:], 100.0, rtol=1e-6)
    assert (sample[schema.SEMANTIC] == schema.SEMANTIC_NONE).all()
    no_depth = OpenUAVSource(tree, load_depth=False).dataset("train", 7, 4)[0]
    assert no_depth[schema.DEPTH].shape == (5, 1, 1)


def test_each_view_folder_fills_its_place_in_the_view_order(tmp_path):
    """front, rear, left, right, down (schema.VIEWS): each view's depth comes from its own folder."""
    codes = {"front": 10, "rear": 20, "left": 30, "right": 40, "down": 50}
    rel = write_episode(
        tmp_path,
        "NewYorkCity",
        "v",
        *straight(11, np.array([0, 0, -10.0]), np.array([1.0, 0, 0]), LEVEL),
        [10, 0, -10],
        depth_value=codes,
    )
    (tmp_path / "trainset.json").write_text(json.dumps([{"json": str(rel), "frame": 0}]))
    depth = OpenUAVSource(tmp_path, view_size=16).dataset("train", 7, 4)[0][schema.DEPTH]
    expected = np.array([codes[v] / 2.55 for v in schema.VIEWS])
    np.testing.assert_allclose(depth[:, 8:, 8:].reshape(5, -1).mean(axis=1), expected, rtol=1e-5)


def test_episode_fields_and_splits(tree):
    src = OpenUAVSource(tree)
    (ep,) = src.episodes("train")
    assert ep.episode_id == "NewYorkCity/a" and ep.map_name == "NewYorkCity"
    assert ep.instruction.startswith("There is a target") and "<image>" not in ep.instruction
    assert ep.object_category == "car" and ep.extras["descriptions"] == ["A red car.", "A small red car."]
    np.testing.assert_allclose(ep.target_position, [30, 0, -10])
    assert ep.image_index.tolist() == [0, 5, 10, 15, 20, 25, 30] and ep.difficulty == "easy"
    assert [e.episode_id for e in src.episodes("unseen_map")] == ["Carla_Town03/b"]
    assert [e.episode_id for e in src.episodes("unseen_object")] == ["BrushifyUrban/c"]
    assert src.episodes("unseen_map")[0].difficulty == "hard"  # 300 m > 250 m
    assert len(src.dataset("unseen_map", 7, 4)) == 2 and len(src.dataset("test_seen", 7, 4)) == 1
    assert src.world() is None
    with pytest.raises(ValueError, match=r"val_holdout=0.05 holds out none of the 1 training episodes"):
        src.episodes("val")
    src = OpenUAVSource(tree, split_files={"val": "seen_valset.json"})
    dm = DynflyDataModule(src, horizon=7, history=4, batch_size=4)
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    assert batch[schema.WAYPOINTS].shape == (4, 7, 3) and batch[schema.HISTORY_DEPTH].shape == (
        4,
        4,
        5,
        16,
        16,
    )


def _break(tree, rel, mutate):
    path = tree / rel
    data = json.loads(path.read_text())
    mutate(data)
    path.write_text(json.dumps(data))


def test_malformed_records_are_skipped_and_reported(tree, caplog):
    _break(tree, "Carla_Town03/b/merged_data.json", lambda d: d.pop("index"))
    _break(tree, "BrushifyUrban/c/merged_data.json", lambda d: d.__setitem__("length", 99))
    (tree / "NewYorkCity/a/mark.json").write_text("{not json")
    with caplog.at_level(logging.WARNING, logger="dynfly.data.openuav"):
        src = OpenUAVSource(tree)
        for split in ("train", "unseen_map", "unseen_object"):
            assert len(src.dataset(split, 7, 4)) == 0
    reasons = {(s.file.split("/")[-3] + "/" + s.file.split("/")[-1], s.field): s.reason for s in src.skipped}
    assert reasons[("Carla_Town03/merged_data.json", "index")] == "missing"
    assert reasons[("BrushifyUrban/merged_data.json", "length")] == "99 != len(index) = 5"
    assert reasons[("NewYorkCity/mark.json", "mark")].startswith("bad json")
    assert src.summary()["train"] == {
        "episodes": 0,
        "samples": 0,
        "skipped_entries": 6,
        "skipped_episodes": 1,
    }
    # each unreadable unseen episode counts in the split its map folder puts it in, and only there
    assert src.summary()["unseen_map"] == {
        "episodes": 0,
        "samples": 0,
        "skipped_entries": 2,
        "skipped_episodes": 1,
    }
    assert src.summary()["unseen_object"] == {
        "episodes": 0,
        "samples": 0,
        "skipped_entries": 1,
        "skipped_episodes": 1,
    }
    assert any("mark.json" in r.message and "bad json" in r.message for r in caplog.records)


def test_wrong_vector_length_and_bad_entries(tree):
    _break(
        tree,
        "NewYorkCity/a/merged_data.json",
        lambda d: d["trajectory_raw_detailed"][3].__setitem__("position", [1, 2]),
    )
    split = json.loads((tree / "unseen_valset.json").read_text())
    split += [
        {"json": "Carla_Town03/b/merged_data.json"},
        {"json": "Carla_Town03/b/merged_data.json", "frame": 40},
    ]
    (tree / "unseen_valset.json").write_text(json.dumps(split))
    src = OpenUAVSource(tree)
    assert len(src.dataset("train", 7, 4)) == 0
    assert len(src.dataset("unseen_map", 7, 4)) == 2
    fields = {s.field: s.reason for s in src.skipped}
    assert fields["trajectory_raw_detailed[3].position"].startswith(
        "expected a list of 3 numbers, got length 2"
    )
    assert fields["[3].frame"] == "missing"
    assert (
        "frame 40 out of range: the episode has 7 image frames"
        in fields["frame of Carla_Town03/b/merged_data.json"]
    )
    # the malformed entry [3] names no map: it counts in both unseen splits, the out-of-range frame in its own
    assert src.summary()["unseen_map"]["skipped_entries"] == 2
    assert len(src.dataset("unseen_object", 7, 4)) == 1
    assert src.summary()["unseen_object"]["skipped_entries"] == 1


def test_a_split_left_empty_by_skipped_records_says_so(tree):
    """The bare "has no samples" said nothing of the 6 malformed entries behind it."""
    (tree / "trainset.json").write_text(
        json.dumps([{"json": "NewYorkCity/a/merged_data.json", "frame": "0"}] * 6)
    )
    data = DynflyDataModule(OpenUAVSource(tree), horizon=7, history=4, batch_size=2)
    with pytest.raises(
        ConfigError,
        match=r"split 'train' of source 'openuav' has no samples \(0 episodes and 6 entries were skipped as "
        r"unreadable: see the warnings above\)",
    ):
        data.setup("fit")


def test_strict_mode_raises_with_file_and_field(tree):
    _break(
        tree,
        "NewYorkCity/a/merged_data.json",
        lambda d: d["trajectory_raw_detailed"][3].__setitem__("orientation", [0, 0, 1]),
    )
    with pytest.raises(
        OpenUAVFormatError,
        match=r"NewYorkCity/a/merged_data\.json: field 'trajectory_raw_detailed\[3\]\.orientation': expected a list of 4 numbers, got length 3",
    ):
        OpenUAVSource(tree, strict=True).dataset("train", 7, 4)
    _break(
        tree,
        "NewYorkCity/a/merged_data.json",
        lambda d: d["trajectory_raw_detailed"][3].__setitem__("orientation", LEVEL),
    )
    (tree / "NewYorkCity/a/frontcamera_depth/000005.png").unlink()
    with pytest.raises(
        OpenUAVFormatError, match=r"000005\.png: field 'front image of frame 1': file not found"
    ):
        OpenUAVSource(tree, strict=True).dataset("test_seen", 7, 4)


def test_bad_settings(tree):
    with pytest.raises(FileNotFoundError, match=r"data\.source\.root"):
        OpenUAVSource(tree / "missing")
    with pytest.raises(ValueError, match="split_files: unknown key 'tests'"):
        OpenUAVSource(tree, split_files={"tests": "x.json"})
    with pytest.raises(OpenUAVFormatError, match=r"split_files\.val.*file not found"):
        OpenUAVSource(tree, split_files={"val": "nothing.json"}).dataset("val", 7, 4)
    for settings, message in (
        ({"unseen_maps": "Carla_Town03"}, r"unseen_maps='Carla_Town03': expected a list of map names"),
        ({"view_size": "abc"}, r"view_size='abc': expected an integer >= 1 or \[h, w\]"),
        ({"view_size": 16.5}, r"view_size=16\.5: expected"),
        ({"view_size": [16]}, r"view_size=\[16\]: expected"),
        ({"split_files": "trainset.json"}, r"split_files='trainset\.json': expected a mapping"),
        ({"val_holdout": "abc"}, r"val_holdout='abc': expected a number in \[0, 1\)"),
        ({"strict": "yes"}, r"data\.source\.strict='yes': expected true or false"),
    ):
        with pytest.raises(ConfigError, match=message):
            OpenUAVSource(tree, **settings)


@pytest.mark.parametrize(
    ("rel", "mutate", "field", "reason"),
    [
        (
            "mark.json",
            lambda d: d.__setitem__("object_name", None),
            "object_name",
            "expected a string, got None",
        ),
        (
            "merged_data.json",
            lambda d: d["trajectory_raw_detailed"][2].__setitem__("position", [[0.0], [10.0], [-10.0]]),
            r"trajectory_raw_detailed\[2\]\.position",
            "not numbers",
        ),
        (
            "merged_data.json",
            lambda d: d["trajectory_raw_detailed"][2].__setitem__("position", ["0", "10", "-10"]),
            r"trajectory_raw_detailed\[2\]\.position",
            "not numbers",
        ),
        (
            "mark.json",
            lambda d: d.__setitem__("target", "here"),
            "target",
            "expected an object with 'position'",
        ),
        (
            "merged_data.json",
            lambda d: d["conversations"][0].pop("value"),
            r"conversations\[0\]\.value",
            "missing",
        ),
        (  # finite in float64, inf once a batch is float32
            "merged_data.json",
            lambda d: d["trajectory_raw_detailed"][2].__setitem__("position", [1e308, 10.0, -10.0]),
            r"trajectory_raw_detailed\[2\]\.position",
            r"\[1e\+308, 10\.0, -10\.0\]: beyond 1e\+06 in magnitude",
        ),
        (
            "mark.json",
            lambda d: d["target"].__setitem__("position", [30.0, -2e6, -10.0]),
            r"target\.position",
            r"\[30\.0, -2000000\.0, -10\.0\]: beyond 1e\+06 in magnitude",
        ),
        (  # its norm overflows, and dividing by it gave a zero quaternion
            "merged_data.json",
            lambda d: d["trajectory_raw_detailed"][1].__setitem__("orientation", [1e300, 1e300, 0.0, 0.0]),
            r"trajectory_raw_detailed\[1\]\.orientation",
            "quaternion too large to normalise",
        ),
    ],
)
def test_a_record_of_the_wrong_type_is_named_not_a_traceback(tree, rel, mutate, field, reason):
    """Each was an AttributeError or a matmul error from deep inside (in the non-strict mode too, killing the run)."""
    _break(tree, f"NewYorkCity/a/{rel}", mutate)
    with pytest.raises(OpenUAVFormatError, match=rf"NewYorkCity/a/{rel}: field '{field}': {reason}"):
        OpenUAVSource(tree, strict=True).dataset("train", 7, 4)
    assert len(OpenUAVSource(tree).dataset("train", 7, 4)) == 0  # not strict: skipped


def test_validation_is_held_out_of_the_training_episodes(tmp_path):
    rels = [
        write_episode(
            tmp_path,
            "NewYorkCity",
            f"e{i}",
            *straight(31, np.array([0, 0, -10.0]), np.array([1.0, 0, 0]), YAW90),
            [30, 0, -10],
        )
        for i in range(4)
    ]
    (tmp_path / "trainset.json").write_text(
        json.dumps([{"json": str(r), "frame": f} for r in rels for f in (0, 1)])
    )
    (tmp_path / "seen_valset.json").write_text(json.dumps([{"json": str(rels[0]), "frame": 0}]))
    src = OpenUAVSource(tmp_path, val_holdout=0.25)
    train, val = ({e.episode_id for e in src.episodes(s)} for s in ("train", "val"))
    assert len(val) == 1 and len(train) == 3 and not train & val  # never trained on
    assert train | val == {f"NewYorkCity/e{i}" for i in range(4)}
    assert len(src.dataset("val", 7, 4)) == 2  # both of the held-out episode's entries
    assert {e.episode_id for e in OpenUAVSource(tmp_path, val_holdout=0.25).episodes("val")} == val  # stable
    named = OpenUAVSource(tmp_path, split_files={"val": "seen_valset.json"}, val_holdout=0.25)
    assert len(named.episodes("train")) == 4 and [e.episode_id for e in named.episodes("val")] == [
        "NewYorkCity/e0"
    ]
    with pytest.raises(ValueError, match=r"val_holdout must be in \[0, 1\), got 1.0"):
        OpenUAVSource(tmp_path, val_holdout=1.0)


def _renumber_images(folder, index: list[int], value_of_frame) -> None:
    """Rename each view's images by image-frame number (000000, 000001, ...), frame f holding value_of_frame(f)."""
    for view_folder in folder.glob("*camera_depth"):
        for png in view_folder.glob("*.png"):
            png.unlink()
        for f in range(len(index)):
            write_png(view_folder / f"{f:06d}.png", np.full((32, 32), value_of_frame(f), np.uint8))


def test_images_named_by_frame_number_are_read_as_their_own_frames(tree):
    """Index [0, 5, ..., 30] with images 000000..000006: frame 1 must read 000001.png, though a 000005.png (frame
    5's) exists too; a per-file fallback read frame 5's image for it."""
    index = json.loads((tree / "NewYorkCity/a/merged_data.json").read_text())["index"]
    assert index == [0, 5, 10, 15, 20, 25, 30]
    _renumber_images(tree / "NewYorkCity/a", index, lambda f: 10 * (f + 1))
    data = OpenUAVSource(tree, strict=True).dataset("train", 7, 4)
    for f in range(6):
        np.testing.assert_allclose(data[f][schema.DEPTH], 10 * (f + 1) / 2.55, rtol=1e-6)


def test_a_16_bit_depth_png_is_named_not_rescaled(tree):
    png = tree / "NewYorkCity/a/frontcamera_depth/000005.png"
    write_png(png, np.full((32, 32), 5100, np.uint16), bits=16)
    with pytest.raises(
        OpenUAVFormatError,
        match=r"000005\.png: field 'front image of frame 1': unreadable png \(a 16-bit png",
    ):
        OpenUAVSource(tree, strict=True).dataset("train", 7, 4)
    source = OpenUAVSource(tree)  # not strict: the episode is skipped, and said to be
    assert len(source.dataset("train", 7, 4)) == 0
    assert "16-bit" in source.skipped[0].reason


def test_a_split_entry_that_is_not_an_object_is_named_by_its_index(tree):
    (tree / "trainset.json").write_text(json.dumps(["NewYorkCity/a/merged_data.json", {"json": "x"}]))
    source = OpenUAVSource(tree)
    assert len(source.dataset("train", 7, 4)) == 0
    fields = {s.field: s.reason for s in source.skipped}
    assert fields["[0]"] == "expected an object with 'json', got 'NewYorkCity/a/merged_data.json'"
    assert fields["[1].frame"] == "missing"
