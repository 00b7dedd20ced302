"""Scene .npz files: round trips, ground truth, malformed and foreign files."""

from __future__ import annotations

import io
import json
import zipfile

import numpy as np
import pytest

from tograsp.core.errors import FileFormatError, InputError
from tograsp.core.observation import Observation
from tograsp.core.records import SceneGroundTruth
from tograsp.io.scene import SCENE_FORMAT, SceneFile, load_scene, save_scene

H, W = 6, 8
K = [[50.5, 0.0, 3.9], [0.0, 51.5, 2.6], [0.0, 0.0, 1.0]]
T = [[0.0, -1.0, 0.0, 0.4], [-1.0, 0.0, 0.0, 0.1], [0.0, 0.0, -1.0, 0.6], [0.0, 0.0, 0.0, 1.0]]


def make_observation() -> Observation:
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8)
    depth = np.full((H, W), 0.75, dtype=np.float32)
    depth[0, 0] = 0.0
    depth[1, 2] = np.nan
    depth[5, 7] = 1.25
    return Observation(rgb, depth, K, T, camera_frame="cam_opt", base_frame="world", depth_scale=1000.0,
                       depth_source="sim:mujoco")


def make_ground_truth() -> SceneGroundTruth:
    instance = np.zeros((H, W), dtype=np.int32)
    instance[2:4, 3:6] = 1
    instance[4:, :2] = 2
    part = np.where(instance == 1, 11, 0).astype(np.int32)
    part[2, 3] = 12
    pose = np.eye(4)
    pose[:3, 3] = [0.5, 0.0, 0.05]
    return SceneGroundTruth(instance, part, object_names={1: "travel_mug", 2: "hammer"},
                            part_names={11: "travel_mug/body", 12: "travel_mug/handle"},
                            part_roles={11: "functional", 12: "grasp"}, object_poses_base={1: pose})


def test_round_trip_without_ground_truth(tmp_path):
    obs = make_observation()
    path = save_scene(tmp_path / "scene.npz", obs, metadata={"seed": 7, "objects": ["mug"]})
    scene = load_scene(path)
    assert isinstance(scene, SceneFile)
    assert scene.ground_truth is None
    assert scene.metadata == {"seed": 7, "objects": ["mug"]}
    got = scene.observation
    np.testing.assert_array_equal(got.rgb, obs.rgb)
    np.testing.assert_array_equal(got.depth_m, obs.depth_m)  # NaN compared equal position-wise
    assert np.isnan(got.depth_m[1, 2]) and got.depth_m[0, 0] == 0.0 and got.depth_m[5, 7] == np.float32(1.25)
    np.testing.assert_array_equal(got.K, K)
    np.testing.assert_array_equal(got.T_base_from_cam, T)
    assert (got.camera_frame, got.base_frame) == ("cam_opt", "world")
    assert got.depth_scale == 1000.0 and got.depth_source == "sim:mujoco"


def test_round_trip_with_ground_truth(tmp_path):
    gt = make_ground_truth()
    scene = load_scene(save_scene(tmp_path / "scene.npz", make_observation(), gt))
    back = scene.ground_truth
    assert back is not None
    np.testing.assert_array_equal(back.instance_mask, gt.instance_mask)
    np.testing.assert_array_equal(back.part_mask, gt.part_mask)
    assert back.object_names == {1: "travel_mug", 2: "hammer"}
    assert back.part_names == {11: "travel_mug/body", 12: "travel_mug/handle"}
    assert back.part_roles == {11: "functional", 12: "grasp"}
    assert sorted(back.object_poses_base) == [1]
    np.testing.assert_array_equal(back.object_poses_base[1][:3, 3], [0.5, 0.0, 0.05])
    assert scene.metadata == {}


def test_ground_truth_without_part_mask_or_poses(tmp_path):
    gt = SceneGroundTruth(np.ones((H, W), dtype=np.int32), object_names={1: "box"})
    back = load_scene(save_scene(tmp_path / "s.npz", make_observation(), gt)).ground_truth
    assert back is not None and back.part_mask is None and back.object_poses_base == {}
    assert back.object_names == {1: "box"}
    np.testing.assert_array_equal(back.instance_mask, np.ones((H, W)))


def test_members_and_meta_json_layout(tmp_path):
    path = tmp_path / "scene.bin"  # written exactly at the path, no suffix appended
    save_scene(path, make_observation(), make_ground_truth())
    assert path.is_file() and not (tmp_path / "scene.bin.npz").exists()
    with np.load(path, allow_pickle=False) as archive:
        assert set(archive.files) == {"rgb", "depth_m", "K", "T_base_from_cam", "meta_json", "gt_instance_mask",
                                      "gt_part_mask", "gt_object_ids", "gt_object_poses_base"}
        assert archive["meta_json"].dtype == np.uint8
        meta = json.loads(archive["meta_json"].tobytes().decode("utf-8"))
        assert archive["depth_m"].dtype == np.float32
    assert meta["format"] == "tograsp-scene/1" == SCENE_FORMAT
    assert meta["camera_frame"] == "cam_opt" and meta["depth_scale"] == 1000.0
    assert meta["ground_truth"]["object_names"] == {"1": "travel_mug", "2": "hammer"}


def _rewrite(src, dst, drop=(), meta_update=None):
    """Copy an .npz scene, dropping members or changing meta_json."""
    with np.load(src, allow_pickle=False) as archive:
        members = {name: archive[name] for name in archive.files if name not in drop}
    if meta_update is not None:
        meta = json.loads(members["meta_json"].tobytes().decode("utf-8"))
        meta.update(meta_update)
        members["meta_json"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(dst, **members)
    return dst


def test_missing_member_is_named(tmp_path):
    good = save_scene(tmp_path / "good.npz", make_observation(), make_ground_truth())
    with pytest.raises(FileFormatError, match="expected a member 'K'"):
        load_scene(_rewrite(good, tmp_path / "no_k.npz", drop=("K",)))
    with pytest.raises(FileFormatError, match="expected a member 'gt_part_mask'"):
        load_scene(_rewrite(good, tmp_path / "no_part.npz", drop=("gt_part_mask",)))


def test_unknown_format_version(tmp_path):
    good = save_scene(tmp_path / "good.npz", make_observation())
    with pytest.raises(FileFormatError, match=r"format version 'tograsp-scene/1', got 'tograsp-scene/99'"):
        load_scene(_rewrite(good, tmp_path / "v99.npz", meta_update={"format": "tograsp-scene/99"}))


def test_foreign_npz(tmp_path):
    path = tmp_path / "foreign.npz"
    np.savez(path, points=np.zeros((3, 3)))
    with pytest.raises(FileFormatError, match="expected a member 'meta_json'"):
        load_scene(path)


def test_truncated_file(tmp_path):
    good = save_scene(tmp_path / "good.npz", make_observation())
    data = good.read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(FileFormatError, match="truncated"):
        load_scene(truncated)


def test_not_an_archive(tmp_path):
    text = tmp_path / "notes.npz"
    text.write_text("hello")
    with pytest.raises(FileFormatError, match="scene file"):
        load_scene(text)
    single = tmp_path / "single.npy"
    np.save(single, np.zeros(3))
    with pytest.raises(FileFormatError, match="a single .npy array"):
        load_scene(single)
    with pytest.raises(FileFormatError, match="no such file"):
        load_scene(tmp_path / "missing.npz")


def test_invalid_array_in_file(tmp_path):
    good = save_scene(tmp_path / "good.npz", make_observation())
    with np.load(good, allow_pickle=False) as archive:
        members = {name: archive[name] for name in archive.files}
    members["K"] = np.array([[0.0, 0, 3.9], [0, 51.5, 2.6], [0, 0, 1]])
    bad = tmp_path / "bad_k.npz"
    np.savez(bad, **members)
    with pytest.raises(FileFormatError, match=r"bad_k.npz.*fx > 0"):
        load_scene(bad)


def test_pickled_member_is_refused(tmp_path):
    good = save_scene(tmp_path / "good.npz", make_observation())
    with np.load(good, allow_pickle=False) as archive:
        members = {name: archive[name] for name in archive.files}
    members["rgb"] = np.array([{"evil": 1}], dtype=object)
    buffer = io.BytesIO()
    np.savez(buffer, **members)
    bad = tmp_path / "pickled.npz"
    bad.write_bytes(buffer.getvalue())
    assert zipfile.is_zipfile(bad)
    with pytest.raises(FileFormatError, match="member 'rgb'"):
        load_scene(bad)


def test_save_bad_arguments(tmp_path):
    obs = make_observation()
    with pytest.raises(InputError, match="JSON-serialisable"):
        save_scene(tmp_path / "a.npz", obs, metadata={"x": np.float32(1.0)})
    with pytest.raises(InputError, match="observation: expected a tograsp.core.Observation"):
        save_scene(tmp_path / "a.npz", {"rgb": obs.rgb})
    small = SceneGroundTruth(np.zeros((2, 2), dtype=np.int32))
    with pytest.raises(InputError, match=r"instance_mask: expected the image size \(6, 8\)"):
        save_scene(tmp_path / "a.npz", obs, small)
    with pytest.raises(InputError, match="path"):
        save_scene(42, obs)


def test_bad_depth_scale_in_meta(tmp_path):
    good = save_scene(tmp_path / "good.npz", make_observation())
    with pytest.raises(FileFormatError, match="depth_scale.*a number or null"):
        load_scene(_rewrite(good, tmp_path / "ds.npz", meta_update={"depth_scale": "1000"}))
