"""Frame folders, single pairs, PCD folders and open_source's kind detection and errors."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from pypcd4 import Encoding, PointCloud

from fallguard.errors import InputError
from fallguard.frame import CameraIntrinsics
from fallguard.geometry import backproject
from fallguard.io import FrameSource, open_source
from fallguard.io.camera_file import write_camera_json
from fallguard.io.folder import FrameFolderSource, timestamp_from_name

K = CameraIntrinsics(80.0, 80.0, 31.5, 23.5, 64, 48)
ROS_YAML = """\
image_width: 64
image_height: 48
camera_name: head
camera_matrix: {rows: 3, cols: 3, data: [90.0, 0, 30.0, 0, 91.0, 22.0, 0, 0, 1]}
distortion_model: plumb_bob
distortion_coefficients: {rows: 1, cols: 5, data: [0, 0, 0, 0, 0]}
"""


def _write_pair(folder, name, depth_mm, ext=".png", seed=0):
    rgb = np.random.default_rng(seed).integers(0, 256, (48, 64, 3), dtype=np.uint8)
    cv2.imwrite(str(folder / f"{name}_color{ext}"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(folder / f"{name}_depth.png"), np.full((48, 64), depth_mm, np.uint16))
    return rgb


def _folder(tmp_path, n=3):
    for i in range(n):
        _write_pair(tmp_path, f"f{i * 5}", 1000 + 100 * i, seed=i)
    write_camera_json(tmp_path / "camera.json", K, 0.001)
    return tmp_path


def test_frame_folder_natural_order_pose_and_evaluator_paths(tmp_path):
    _folder(tmp_path)  # f0, f5, f10: natural order, not f0, f10, f5
    T = np.eye(4)
    T[:3, 3] = [1.0, 2.0, 1.1]
    (tmp_path / "f5_pose.json").write_text(json.dumps({"T_world_camera": T.tolist()}))
    cv2.imwrite(str(tmp_path / "f5_label.png"), np.zeros((48, 64), np.uint16))
    (tmp_path / "f5_gt.json").write_text("{}")
    src = open_source(tmp_path)
    assert isinstance(src, FrameSource)
    assert src.kind == "frame_folder" and len(src) == 3
    frames = list(src)
    assert [f.frame_id for f in frames] == ["f0", "f5", "f10"]
    assert [float(f.depth_m[0, 0]) for f in frames] == pytest.approx([1.0, 1.1, 1.2])
    assert frames[0].T_world_camera is None
    assert np.array_equal(frames[1].T_world_camera, T)
    rec = src.records[1]
    assert rec.label_path == tmp_path / "f5_label.png" and rec.gt_path == tmp_path / "f5_gt.json"
    assert frames[1].meta["record"] is rec
    d = src.describe()
    assert d["poses"] == 1 and d["label_files"] == 1 and d["ground_truth_files"] == 1
    assert d["intrinsics_from"] == str(tmp_path / "camera.json")
    assert d["depth_scale_m"] == 0.001


def test_camera_yaml_beside_frames_and_argument_override(tmp_path):
    _write_pair(tmp_path, "a", 500)
    (tmp_path / "camera.yaml").write_text(ROS_YAML)
    f = next(iter(open_source(tmp_path)))
    assert (f.intrinsics.fx_px, f.intrinsics.cy_px) == (90.0, 22.0)
    assert f.depth_m[3, 3] == np.float32(0.5)  # ROS files have no scale: millimetres
    f = next(iter(open_source(tmp_path, camera=K, depth_scale_m=0.002)))
    assert f.intrinsics == K and f.depth_m[3, 3] == np.float32(1.0)


def test_single_pair_by_color_or_depth_path(tmp_path):
    _folder(tmp_path)
    for given in ("f5_color.png", "f5_depth.png"):
        src = open_source(tmp_path / given)
        assert src.kind == "rgbd_pair" and len(src) == 1
        assert next(iter(src)).frame_id == "f5"
    _write_pair(tmp_path, "j", 700, ext=".jpg")
    assert next(iter(open_source(tmp_path / "j_color.jpg"))).color.shape == (48, 64, 3)


def test_skip_bad_frames(tmp_path):
    _folder(tmp_path, 4)
    data = (tmp_path / "f5_depth.png").read_bytes()
    (tmp_path / "f5_depth.png").write_bytes(data[: len(data) // 2])
    cv2.imwrite(str(tmp_path / "f10_depth.png"), np.zeros((24, 32), np.uint16))
    src = open_source(tmp_path)
    with pytest.raises(InputError, match=r"f5_depth\.png: truncated PNG"):
        list(src)
    frames = list(src.iter_frames(skip_bad=True))
    assert [f.frame_id for f in frames] == ["f0", "f15"]
    assert len(src.errors) == 2
    assert "f5_depth.png: truncated PNG" in str(src.errors[0])
    assert "f10_depth.png: depth is 32x24 but color f10_color.png is 64x48" in str(src.errors[1])


def test_bad_pose_file(tmp_path):
    _folder(tmp_path, 1)
    (tmp_path / "f0_pose.json").write_text(json.dumps({"T_world_camera": [[1, 0], [0, 1]]}))
    with pytest.raises(InputError, match=r"f0_pose\.json: 'T_world_camera' must be a finite 4x4"):
        next(iter(open_source(tmp_path)))


def test_color_only_frames(tmp_path):
    _folder(tmp_path, 2)
    (tmp_path / "f5_depth.png").unlink()
    src = open_source(tmp_path)
    assert src.describe()["color_only_frames"] == 1
    assert [f.depth_m is None for f in src] == [False, True]
    cv2.imwrite(str(tmp_path / "lost_depth.png"), np.zeros((48, 64), np.uint16))
    assert open_source(tmp_path).describe()["depth_without_color"] == ["lost_depth.png"]


def test_errors_of_open_source(tmp_path):
    with pytest.raises(InputError, match=r"missing: no such file or folder"):
        open_source(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError) as info:
        open_source(tmp_path / "empty")
    assert str(info.value) == f"{tmp_path / 'empty'}: empty folder"
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("x")
    with pytest.raises(InputError, match="no frames found"):
        open_source(tmp_path / "other")
    with pytest.raises(InputError, match=r"unknown kind of input '\.txt'"):
        open_source(tmp_path / "other" / "notes.txt")
    (tmp_path / "nocam").mkdir()
    _write_pair(tmp_path / "nocam", "a", 900)
    with pytest.raises(InputError, match=r"no camera file .* pass --camera"):
        open_source(tmp_path / "nocam")
    (tmp_path / "nocam" / "camera.json").write_text('{"fy": 1}')
    with pytest.raises(InputError, match=r"camera\.json: camera file has no 'fx'"):
        open_source(tmp_path / "nocam")


def _organized_pcd(path, depth_m, intr, rgb, encoding=Encoding.BINARY_COMPRESSED):
    xyz = backproject(depth_m, intr).reshape(-1, 3)
    packed = PointCloud.encode_rgb(rgb.reshape(-1, 3))
    pc = PointCloud.from_points(
        [xyz[:, 0], xyz[:, 1], xyz[:, 2], packed],
        ("x", "y", "z", "rgb"),
        (np.float32, np.float32, np.float32, np.float32),
    )
    h, w = depth_m.shape
    pc.metadata = pc.metadata.derive(width=w, height=h)
    pc.save(path, encoding=encoding)
    return path


def test_folder_without_camera_fits_intrinsics_from_pcd(tmp_path):
    rgb = _write_pair(tmp_path, "cap", 1234)
    depth = np.full((48, 64), 1.234, np.float32)
    depth[10:20, 10:30] = np.nan
    _organized_pcd(tmp_path / "cap.pcd", depth, K, rgb)
    src = open_source(tmp_path)
    assert src.kind == "frame_folder"
    assert src.describe()["intrinsics_from"].startswith("fitted to cap.pcd (RMS")
    f = next(iter(src))
    assert f.intrinsics.fx_px == pytest.approx(80.0, abs=1e-3)
    assert f.intrinsics.cx_px == pytest.approx(31.5, abs=1e-3)
    assert src.records[0].pcd_path == tmp_path / "cap.pcd"


def test_pcd_folder_source(tmp_path):
    rng = np.random.default_rng(3)
    for i in range(2):
        depth = rng.uniform(0.5, 3.0, (48, 64)).astype(np.float32)
        rgb = rng.integers(0, 256, (48, 64, 3), dtype=np.uint8)
        _organized_pcd(tmp_path / f"c{i}.pcd", depth, K, rgb)
    src = open_source(tmp_path)
    assert src.kind == "pcd" and len(src) == 2
    d = src.describe()
    assert d["depth_scale_m"] is None
    assert d["intrinsics"]["fy"] == pytest.approx(80.0, abs=1e-3)
    frames = list(src)
    assert [f.frame_id for f in frames] == ["c0", "c1"]
    src_k = open_source(tmp_path / "c1.pcd", camera=K)
    assert next(iter(src_k)).intrinsics == K


def test_timestamp_from_name():
    assert timestamp_from_name("1305031102.175304") == 1305031102.175304
    assert timestamp_from_name("frame_20121214T142255.814212") == pytest.approx(
        1355494975.814212, abs=1e-6
    )
    assert timestamp_from_name("learn3") == 0.0


def test_only_missing_name_is_an_error(tmp_path):
    _folder(tmp_path, 1)
    with pytest.raises(InputError, match="no NAME_color"):
        FrameFolderSource(tmp_path, only="zzz")


def test_folder_with_unusable_pcd_and_no_camera(tmp_path):
    _write_pair(tmp_path, "cap", 1000)
    (tmp_path / "cap.pcd").write_text("not a cloud\n")
    with pytest.raises(InputError) as info:
        open_source(tmp_path)
    message = str(info.value)
    assert message.startswith(f"{tmp_path}: no camera file, and fitting one to cap.pcd failed")
    assert message.endswith("pass --camera") and "\n" not in message
    assert next(iter(open_source(tmp_path, camera=K))).intrinsics == K
