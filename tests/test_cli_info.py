"""``fallguard info`` through the real CLI entry point."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from fallguard.cli import main
from fallguard.frame import CameraIntrinsics
from fallguard.io.camera_file import write_camera_json


def _folder(tmp_path):
    for i, mm in enumerate([800, 1600]):
        cv2.imwrite(str(tmp_path / f"s{i}_color.png"), np.full((48, 64, 3), 50, np.uint8))
        raw = np.full((48, 64), mm, np.uint16)
        raw[:, :16] = 0
        cv2.imwrite(str(tmp_path / f"s{i}_depth.png"), raw)
    (tmp_path / "s1_pose.json").write_text(json.dumps({"T_world_camera": np.eye(4).tolist()}))
    (tmp_path / "s0_gt.json").write_text("{}")
    write_camera_json(tmp_path / "camera.json", CameraIntrinsics(70, 71, 31.5, 23.5, 64, 48), 0.001)
    return tmp_path


def test_info_text(tmp_path, capsys):
    assert main(["info", str(_folder(tmp_path))]) == 0
    out = capsys.readouterr().out
    assert "kind: frame_folder" in out
    assert "frames: 2" in out
    assert "resolution: 64x48" in out
    assert "intrinsics: fx=70.000 fy=71.000 cx=31.500 cy=23.500 64x48" in out
    assert f"intrinsics from: {tmp_path / 'camera.json'}" in out
    assert "poses: 1" in out and "ground truth files: 1" in out
    assert "depth without color: none" in out
    assert "depth m: min 0.800  median 1.200  max 1.600 m  (75.0% valid, first 2 frames)" in out


def test_info_json_with_camera_and_scale(tmp_path, capsys):
    _folder(tmp_path)
    cam = write_camera_json(tmp_path / "other.json", CameraIntrinsics(90, 90, 32, 24, 64, 48), None)
    argv = ["info", str(tmp_path), "--camera", str(cam), "--depth-scale", "0.0005", "--json"]
    assert main([*argv, "--frames", "1"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["intrinsics"]["fx"] == 90
    assert info["intrinsics_from"] == f"argument ({cam})"
    assert info["depth_scale_m"] == 0.0005 and info["depth_scale_from"] == "argument"
    assert info["sampled_frames"] == 1
    assert info["depth_m"] == {"min": 0.4, "median": 0.4, "max": 0.4, "valid_fraction": 0.75}


def test_info_reports_bad_frames_without_crashing(tmp_path, capsys):
    _folder(tmp_path)
    (tmp_path / "s1_depth.png").write_bytes((tmp_path / "s1_depth.png").read_bytes()[:60])
    assert main(["info", str(tmp_path), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["sampled_frames"] == 1
    assert len(info["bad_frames"]) == 1 and "s1_depth.png: truncated PNG" in info["bad_frames"][0]


@pytest.mark.parametrize("case", ["missing", "empty", "no_fx"])
def test_info_errors_are_one_line(tmp_path, capsys, case):
    path = tmp_path / "x"
    if case == "empty":
        path.mkdir()
    elif case == "no_fx":
        path = _folder(tmp_path)
        (path / "camera.json").write_text('{"fy": 1}')
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("fallguard info: error: ") and "\n" not in err
    expected = {"missing": "no such file or folder", "empty": "empty folder", "no_fx": "no 'fx'"}
    assert expected[case] in err


def test_info_on_shared_mosd(shared_data, capsys):
    assert main(["info", str(shared_data / "mosd"), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["frames"] == 78 and info["resolution"] == "640x480"
    assert info["intrinsics"] == {
        "fx": 525.0, "fy": 525.0, "cx": 319.5, "cy": 239.5, "width": 640, "height": 480
    }  # fmt: skip
    assert info["label_files"] == 78
    assert 0.4 < info["depth_m"]["min"] < info["depth_m"]["median"] < info["depth_m"]["max"] < 2.0


def test_info_on_shared_pcd(shared_data, capsys):
    pcd = shared_data / "pcl_floor" / "frame_20121214T142255.814212.pcd"
    assert main(["info", str(pcd)]) == 0
    out = capsys.readouterr().out
    assert "kind: pcd" in out and "intrinsics from: fitted to each cloud" in out
    assert "fx=525.000 fy=525.000 cx=320.000 cy=240.000 640x480" in out


def test_info_inline_camera_on_shared_tum(shared_data, capsys):
    argv = ["info", str(shared_data / "tum"), "--camera", "525,525,319.5,239.5,640,480"]
    assert main([*argv, "--depth-scale", "0.0002", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["intrinsics"]["cx"] == 319.5 and info["intrinsics_from"] == "argument"
    assert info["depth_m"]["median"] == pytest.approx(2.415, abs=1e-3)


def test_info_bad_inline_camera(tmp_path, capsys):
    assert main(["info", str(_folder(tmp_path)), "--camera", "525,525,319.5"]) == 2
    err = capsys.readouterr().err
    assert "--camera: expected a file or fx,fy,cx,cy,width,height" in err


@pytest.mark.parametrize("fmt", ["ros1", "ros2-mcap"])
def test_open_source_and_info_hand_bags_to_the_rosbag_reader(tmp_path, capsys, fmt):
    from bagtools import T0_S, BagSpec, write_bag
    from fallguard.io import FrameSource, open_source

    times = [T0_S + 0.05 + i / 15.0 for i in range(4)]
    bag = write_bag(tmp_path / ("rec.bag" if fmt == "ros1" else "rec"), BagSpec(times), fmt)
    src = open_source(bag)
    assert isinstance(src, FrameSource) and src.kind == "rosbag" and len(src) == 4
    assert main(["info", str(bag), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["kind"] == "rosbag" and info["frames"] == 4 and info["resolution"] == "80x60"
