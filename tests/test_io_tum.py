"""TUM RGB-D sequences: association by timestamp, interpolated poses, depth factor, errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fallguard.errors import InputError
from fallguard.frame import CameraIntrinsics
from fallguard.io import open_source
from fallguard.io.tum import TumOptions, TumSource, associate, interpolate_pose

RGB_STAMPS = [1.000, 1.033, 1.066, 1.100, 1.300, 1.500]
DEPTH_STAMPS = [1.005, 1.030, 1.070, 1.112, 1.310]  # none near 1.500
Q90 = Rotation.from_euler("z", 90, degrees=True).as_quat()  # x y z w


def _write_sequence(folder, groundtruth=True):
    (folder / "rgb").mkdir()
    (folder / "depth").mkdir()
    rgb_lines = ["# color images", "# file: 'test.bag'", "# timestamp filename"]
    for i, t in enumerate(RGB_STAMPS):
        img = np.full((48, 64, 3), 10 * i, np.uint8)
        cv2.imwrite(str(folder / "rgb" / f"{t:.6f}.png"), img)
        rgb_lines.append(f"{t:.6f} rgb/{t:.6f}.png")
    depth_lines = ["# depth maps"]
    for i, t in enumerate(DEPTH_STAMPS):
        raw = np.full((48, 64), 5000 + 1000 * i, np.uint16)  # 1.0 m, 1.2 m, ...
        raw[0, 0] = 0
        cv2.imwrite(str(folder / "depth" / f"{t:.6f}.png"), raw)
        depth_lines.append(f"{t:.6f} depth/{t:.6f}.png")
    (folder / "rgb.txt").write_text("\n".join(rgb_lines) + "\n")
    (folder / "depth.txt").write_text("\n".join(depth_lines) + "\n")
    if groundtruth:
        gt = [
            "# ground truth trajectory",
            "# timestamp tx ty tz qx qy qz qw",
            "1.0 0 0 0 0 0 0 1",
            "1.1 1 2 3 " + " ".join(f"{q:.12f}" for q in Q90),
        ]
        (folder / "groundtruth.txt").write_text("\n".join(gt) + "\n")
    return folder


def test_associate_nearest_one_to_one():
    pairs = associate(np.array(RGB_STAMPS), np.array(DEPTH_STAMPS), 0.02)
    assert pairs == [(0, 0), (1, 1), (2, 2), (3, 3), (4, 4)]
    # 1.112 is 0.012 from 1.100: within 0.02, outside 0.01.
    assert (3, 3) not in associate(np.array(RGB_STAMPS), np.array(DEPTH_STAMPS), 0.01)
    # Two colors want the same depth: the closer one gets it, the other none.
    assert associate(np.array([1.0, 1.004]), np.array([1.003]), 0.02) == [(1, 0)]
    # Unsorted depth stamps still map back to their own indices.
    assert associate(np.array([2.0, 1.0]), np.array([1.01, 2.01]), 0.02) == [(0, 1), (1, 0)]
    assert associate(np.array([]), np.array([1.0])) == []


def test_interpolate_pose_slerp():
    gt = np.array([[1.0, 0, 0, 0, 0, 0, 0, 1], [1.1, 1, 2, 3, *Q90]])
    # Rows 0.1 s apart: allow that gap (real TUM ground truth comes at 100 Hz).
    T = interpolate_pose(gt, 1.075, max_gap_s=0.15)
    assert np.allclose(T[:3, 3], [0.75, 1.5, 2.25])
    angle = Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True)
    assert np.allclose(angle, [0, 0, 67.5])
    assert np.allclose(interpolate_pose(gt, 1.1, 0.15)[:3, 3], [1, 2, 3])
    assert np.allclose(interpolate_pose(gt, 1.2, 0.15)[:3, 3], [1, 2, 3])  # held within the gap
    assert interpolate_pose(gt, 1.3, 0.15) is None
    assert interpolate_pose(gt, 1.05, 0.05) is None  # rows further apart than allowed
    gapped = np.array([[1.0, 0, 0, 0, 0, 0, 0, 1], [2.0, 1, 1, 1, 0, 0, 0, 1]])
    assert interpolate_pose(gapped, 1.5) is None  # tracking lost: no guessed pose
    assert interpolate_pose(gapped, 1.5, max_gap_s=2.0)[0, 3] == pytest.approx(0.5)


SMALL_CAMERA = CameraIntrinsics(50.0, 50.0, 31.5, 23.5, 64, 48)


def test_tum_sequence(tmp_path):
    options = TumOptions(max_pose_gap_s=0.15)  # the test trajectory has rows 0.1 s apart
    src = open_source(_write_sequence(tmp_path), camera=SMALL_CAMERA, tum_options=options)
    assert isinstance(src, TumSource) and src.kind == "tum"
    assert len(src) == 5
    frames = list(src)
    assert [f.timestamp_s for f in frames] == RGB_STAMPS[:5]
    assert frames[0].frame_id == "1.000000"
    assert [float(f.depth_m[5, 5]) for f in frames] == pytest.approx([1.0, 1.2, 1.4, 1.6, 1.8])
    assert np.isnan(frames[0].depth_m[0, 0])
    assert frames[2].color[0, 0].tolist() == [20, 20, 20]
    assert frames[0].intrinsics == SMALL_CAMERA
    # Poses at the color stamps: 1.066 is 66 % of the way from 1.0 to 1.1.
    assert np.allclose(frames[0].T_world_camera, np.eye(4))
    assert np.allclose(frames[2].T_world_camera[:3, 3], [0.66, 1.32, 1.98])
    yaw = Rotation.from_matrix(frames[2].T_world_camera[:3, :3]).as_euler("xyz", degrees=True)
    assert yaw[2] == pytest.approx(0.66 * 90)
    assert frames[4].T_world_camera is None  # 1.3 is beyond the trajectory
    d = src.describe()
    assert d["poses"] == 4 and d["unpaired_color_images"] == 1 and d["groundtruth"] is True
    assert d["depth_scale_from"] == "TUM default (1/5000 m)"


def test_tum_camera_tolerance_and_no_groundtruth(tmp_path):
    _write_sequence(tmp_path, groundtruth=False)
    cam = CameraIntrinsics(520.0, 521.0, 31.5, 23.5, 64, 48)
    src = open_source(tmp_path, camera=cam, tum_options=TumOptions(max_dt_s=0.006))
    assert len(src) == 3  # 1.100/1.112 and 1.300/1.310 are more than 6 ms apart
    f = next(iter(src))
    assert f.intrinsics == cam and f.T_world_camera is None
    assert src.describe()["poses"] == 0


def test_tum_default_camera_size_mismatch_is_clear(tmp_path):
    # Without a camera the TUM default (640x480) is assumed; 64x48 images then fail clearly.
    src = open_source(_write_sequence(tmp_path))
    assert "TUM default camera" in src.describe()["intrinsics_from"]
    with pytest.raises(InputError, match=r"camera is 640x480 but 1\.000000\.png is 64x48"):
        next(iter(src))


def test_tum_errors(tmp_path):
    _write_sequence(tmp_path)
    (tmp_path / "groundtruth.txt").write_text("1.0 0 0 0 0 0 1\n")
    with pytest.raises(InputError, match=r"groundtruth\.txt: line 1: expected 8 numbers, got 7"):
        open_source(tmp_path)
    (tmp_path / "groundtruth.txt").unlink()
    (tmp_path / "depth.txt").write_text("# nothing near\n9.0 depth/x.png\n")
    with pytest.raises(InputError, match=r"no color/depth pair within 0\.02 s"):
        open_source(tmp_path)
    (tmp_path / "rgb.txt").write_text("abc rgb/x.png\n")
    with pytest.raises(InputError, match=r"rgb\.txt: line 1: bad timestamp 'abc'"):
        open_source(tmp_path)


def test_tum_missing_image_is_skippable(tmp_path):
    _write_sequence(tmp_path)
    (tmp_path / "depth" / f"{DEPTH_STAMPS[1]:.6f}.png").unlink()
    src = open_source(tmp_path, camera=SMALL_CAMERA)
    frames = list(src.iter_frames(skip_bad=True))
    assert len(frames) == 4 and len(src.errors) == 1
    assert "1.030000.png: depth image not found" in str(src.errors[0])


def test_tum_folder_missing_depth_list_names_it(tmp_path):
    from fallguard.errors import InputError
    from fallguard.io import open_source

    (tmp_path / "rgb.txt").write_text("# color images\n1.0 rgb/1.0.png\n")
    with pytest.raises(InputError, match=r"depth\.txt: missing: a TUM sequence needs it"):
        open_source(tmp_path)
