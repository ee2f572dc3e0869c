"""Camera files: flat JSON and ROS camera_info YAML, and their error messages."""

from __future__ import annotations

import json

import pytest

from fallguard.errors import InputError
from fallguard.frame import CameraIntrinsics
from fallguard.io.camera_file import read_camera_file, write_camera_json

# As written by ROS camera_calibration (camera_info_manager's YAML form).
ROS_YAML = """\
image_width: 640
image_height: 480
camera_name: xtion_rgb
camera_matrix:
  rows: 3
  cols: 3
  data: [538.1, 0, 316.2, 0, 540.4, 243.7, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.041, -0.112, 0.0012, -0.0007, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [540.2, 0, 315.8, 0, 0, 542.9, 243.1, 0, 0, 0, 1, 0]
"""


def test_json_round_trip(tmp_path):
    intr = CameraIntrinsics(600.5, 601.25, 330.0, 250.5, 640, 480, (0.1, -0.2, 0.0, 0.0, 0.01))
    path = write_camera_json(tmp_path / "sub" / "camera.json", intr, 0.00025, {"note": "x"})
    cam = read_camera_file(path)
    assert cam.intrinsics == intr
    assert cam.depth_scale_m == 0.00025
    assert cam.path == path
    assert json.loads(path.read_text())["note"] == "x"


def test_json_without_depth_scale(tmp_path):
    path = tmp_path / "camera.json"
    write_camera_json(path, CameraIntrinsics(500, 500, 159.5, 119.5, 320, 240), None)
    cam = read_camera_file(path)
    assert cam.depth_scale_m is None
    assert cam.intrinsics.shape == (240, 320)
    assert cam.intrinsics.distortion == ()


def test_ros_yaml(tmp_path):
    path = tmp_path / "xtion.yaml"
    path.write_text(ROS_YAML)
    cam = read_camera_file(path)
    k = cam.intrinsics
    assert (k.fx_px, k.fy_px, k.cx_px, k.cy_px) == (538.1, 540.4, 316.2, 243.7)
    assert (k.width_px, k.height_px) == (640, 480)
    assert k.distortion == (0.041, -0.112, 0.0012, -0.0007, 0.0)
    assert cam.camera_name == "xtion_rgb"
    assert cam.depth_scale_m is None


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match=r"nope\.json: camera file not found"):
        read_camera_file(tmp_path / "nope.json")


def test_json_without_fx(tmp_path):
    path = tmp_path / "camera.json"
    path.write_text(json.dumps({"fy": 525, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}))
    with pytest.raises(InputError) as info:
        read_camera_file(path)
    assert str(info.value) == f"{path}: camera file has no 'fx'"


def test_json_bad_values(tmp_path):
    path = tmp_path / "camera.json"
    base = {"fx": 525, "fy": 525, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480}
    path.write_text(json.dumps({**base, "fx": "525"}))
    with pytest.raises(InputError, match="'fx' must be a finite number"):
        read_camera_file(path)
    path.write_text(json.dumps({**base, "fx": -1}))
    with pytest.raises(InputError, match=r"camera\.json: fx_px must be a positive number"):
        read_camera_file(path)
    path.write_text(json.dumps({**base, "width": 640.5}))
    with pytest.raises(InputError, match="'width' must be a positive integer"):
        read_camera_file(path)
    path.write_text(json.dumps({**base, "depth_scale": 0}))
    with pytest.raises(InputError, match="'depth_scale' must be positive"):
        read_camera_file(path)
    path.write_text("[1, 2]")
    with pytest.raises(InputError, match="must hold a mapping, got list"):
        read_camera_file(path)


def test_unreadable_json(tmp_path):
    path = tmp_path / "camera.json"
    path.write_text('{"fx": 525,\n "fy": }')
    with pytest.raises(InputError, match=r"unreadable JSON at line 2"):
        read_camera_file(path)


def test_unreadable_yaml(tmp_path):
    path = tmp_path / "camera.yaml"
    path.write_text("image_width: 640\ncamera_matrix: {rows: 3, cols: 3, data: [1, 2\n")
    with pytest.raises(InputError) as info:
        read_camera_file(path)
    message = str(info.value)
    assert message.startswith(f"{path}: unreadable YAML at line")
    assert "\n" not in message


def test_ros_yaml_problems(tmp_path):
    path = tmp_path / "camera.yaml"
    k_line = "data: [538.1, 0, 316.2, 0, 540.4, 243.7, 0, 0, 1]"
    path.write_text(ROS_YAML.replace(k_line, "data: [1]"))
    with pytest.raises(InputError, match=r"'camera_matrix\.data' must hold 9 numbers, got 1"):
        read_camera_file(path)
    path.write_text(ROS_YAML.replace("plumb_bob", "equidistant"))
    with pytest.raises(InputError, match="distortion_model 'equidistant' is not supported"):
        read_camera_file(path)
    path.write_text(ROS_YAML.replace("image_width: 640\n", ""))
    with pytest.raises(InputError, match="camera file has no 'image_width'"):
        read_camera_file(path)
    # An uncalibrated camera_info has an all-zero K.
    path.write_text(ROS_YAML.replace("538.1, 0, 316.2, 0, 540.4, 243.7", "0, 0, 0, 0, 0, 0"))
    with pytest.raises(InputError, match="fx = 0"):
        read_camera_file(path)
