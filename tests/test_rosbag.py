"""The ROS bag reader on bags written here with rosbags' writers (ROS 1, ROS 2 sqlite3 and mcap)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from bagtools import (
    CAMERA,
    T0_S,
    BagSpec,
    T_world_camera,
    color_image,
    floor_depth_m,
    write_bag,
)
from fallguard.errors import InputError
from fallguard.io.rosbag import RosbagSource, is_rosbag

# 15 Hz images between 10 Hz TF samples: poses must be interpolated.
TIMES_S = [T0_S + 0.05 + i / 15.0 for i in range(8)]


def _bag(tmp_path, fmt="ros1", **kw):
    name = "rec.bag" if fmt == "ros1" else "rec"
    return write_bag(tmp_path / name, BagSpec(image_times_s=list(TIMES_S), **kw), fmt)


@pytest.mark.parametrize("fmt", ["ros1", "ros2-sqlite3", "ros2-mcap"])
def test_reads_frames_poses_and_depth(tmp_path, fmt):
    path = _bag(tmp_path, fmt)
    assert is_rosbag(path)
    src = RosbagSource(path)
    assert src.color_topic == "/camera/color/image_raw"
    assert src.depth_topic == "/camera/aligned_depth_to_color/image_raw"
    assert src.info_topic == "/camera/color/camera_info"
    assert src.world_frame == "map"  # the root of the camera's TF tree
    assert len(src) == len(TIMES_S)
    frames = list(src)
    assert [f.timestamp_s for f in frames] == pytest.approx(TIMES_S, abs=1e-6)
    for i, (frame, t_s) in enumerate(zip(frames, TIMES_S, strict=True)):
        assert frame.intrinsics == CAMERA
        np.testing.assert_array_equal(frame.color, color_image(i))
        # Interpolated pose (linear translation, slerp) equals the analytic chain.
        np.testing.assert_allclose(frame.T_world_camera, T_world_camera(t_s), atol=1e-6)
        # 16UC1 depth is millimetres: 0.5 mm rounding at most.
        expected = floor_depth_m(T_world_camera(t_s + 0.004))
        valid = np.isfinite(expected) & (expected < 65.0)
        np.testing.assert_allclose(frame.depth_m[valid], expected[valid], atol=5.1e-4)
        assert frame.meta["pair_dt_s"] == pytest.approx(0.004, abs=1e-6)
    d = src.describe()
    assert d["kind"] == "rosbag" and d["format"] == fmt and d["frames"] == len(TIMES_S)
    assert {"map", "odom", "base_footprint", "head_link", "camera_optical"} <= set(d["tf_frames"])


def test_camera_looks_down_from_head_height(tmp_path):
    frame = next(iter(RosbagSource(_bag(tmp_path))))
    T = frame.T_world_camera
    # The head is 1.1 m up; the lens 5 cm ahead of it along the 30-deg-down head axis.
    assert T[2, 3] == pytest.approx(1.1 - 0.05 * np.sin(np.radians(30)), abs=1e-9)
    optical_axis_world = T[:3, 2]
    pitch_deg = np.degrees(np.arcsin(-optical_axis_world[2]))
    assert pitch_deg == pytest.approx(30.0, abs=1e-6)


@pytest.mark.parametrize(
    ("color_encoding", "depth_encoding"), [("bgr8", "32FC1"), ("rgb8", "32FC1"), ("bgr8", "16UC1")]
)
def test_encodings(tmp_path, color_encoding, depth_encoding):
    path = _bag(tmp_path, color_encoding=color_encoding, depth_encoding=depth_encoding)
    frames = list(RosbagSource(path))
    assert len(frames) == len(TIMES_S)
    np.testing.assert_array_equal(frames[3].color, color_image(3))  # channel order restored
    expected = floor_depth_m(T_world_camera(TIMES_S[3] + 0.004))
    tol = 1e-6 if depth_encoding == "32FC1" else 5.1e-4
    np.testing.assert_allclose(frames[3].depth_m, expected, atol=tol, equal_nan=True)


def test_pairing_tolerance(tmp_path):
    # Depth 30 ms after color: outside the default 20 ms, inside a 50 ms tolerance.
    path = _bag(tmp_path, depth_dt_s=0.03)
    src = RosbagSource(path)
    assert len(src) == 0 and src.describe()["unpaired_color_images"] == len(TIMES_S)
    src = RosbagSource(path, max_pair_dt_s=0.05)
    assert len(src) == len(TIMES_S)
    assert all(f.meta["pair_dt_s"] == pytest.approx(0.03, abs=1e-6) for f in src)


def test_ambiguous_topics_are_listed_and_can_be_named(tmp_path):
    extra = {"/camera/depth/image_rect_raw": "16UC1", "/webcam/image_raw": "bgr8"}
    path = _bag(tmp_path, extra_image_topics=extra)
    with pytest.raises(
        InputError,
        match=r"several color topics .*/camera/color/image_raw.*"
        r"/webcam/image_raw.*--color-topic",
    ):
        RosbagSource(path)
    src = RosbagSource(path, color_topic="/camera/color/image_raw")
    # The aligned depth topic wins over the raw one without being named.
    assert src.depth_topic == "/camera/aligned_depth_to_color/image_raw"
    assert len(src) == len(TIMES_S)
    with pytest.raises(InputError, match="depth topic '/nope' not in the bag"):
        RosbagSource(path, color_topic="/camera/color/image_raw", depth_topic="/nope")


def test_named_world_frame(tmp_path):
    src = RosbagSource(_bag(tmp_path), world_frame="odom")
    frame = next(iter(src))
    from bagtools import T_map_odom

    expected = np.linalg.inv(T_map_odom(TIMES_S[0])) @ T_world_camera(TIMES_S[0])
    np.testing.assert_allclose(frame.T_world_camera, expected, atol=1e-6)


def test_missing_camera_info_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="no sensor_msgs/CameraInfo topic"):
        RosbagSource(_bag(tmp_path, with_info=False))
    frames = list(RosbagSource(tmp_path / "rec.bag", camera=CAMERA))
    assert len(frames) == len(TIMES_S)


def test_bad_message_is_skipped_with_a_warning(tmp_path, caplog):
    src = RosbagSource(_bag(tmp_path, bad_color_at=2))
    with pytest.raises(InputError, match=r"data has .* bytes"):
        list(src)
    with caplog.at_level(logging.WARNING):
        frames = list(src.iter_frames(skip_bad=True))
    assert len(frames) == len(TIMES_S) - 1
    assert len(src.errors) == 1 and "image_raw" in str(src.errors[0])
    assert any("skipping bad frame" in r.message for r in caplog.records)


def test_not_a_bag(tmp_path):
    (tmp_path / "x.bag").write_bytes(b"not a bag at all")
    with pytest.raises(InputError, match="cannot read bag"):
        RosbagSource(tmp_path / "x.bag")
    with pytest.raises(InputError, match="no such file"):
        RosbagSource(tmp_path / "missing.bag")
    assert not is_rosbag(tmp_path)


def test_pose_unknown_for_a_frame_not_in_tf(tmp_path, caplog):
    with caplog.at_level(logging.WARNING):
        src = RosbagSource(_bag(tmp_path), world_frame="map", camera_frame="nowhere")
    assert any("not in the bag's TF tree" in r.message for r in caplog.records)
    frame = next(iter(src))
    assert frame.T_world_camera is None and "nowhere" in frame.meta["pose_error"]


@pytest.mark.parametrize("fmt", ["ros1", "ros2-mcap"])
def test_writer_round_trip_of_simulated_frames(tmp_path, fmt):
    from fallguard.geometry import head_camera_pose
    from fallguard.io.rosbag_writer import write_frames_bag
    from fallguard.sim import paper_scene, render

    frames = [
        render(paper_scene(camera_x_m=0.3 * i, camera_yaw_deg=20.0 * i), noise=None)[0]
        for i in range(2)
    ]
    stamps = [T0_S + 0.1, T0_S + 0.3]
    path = tmp_path / ("sim.bag" if fmt == "ros1" else "sim")
    write_frames_bag(path, frames, stamps, head_camera_pose(1.1, 40.0), fmt=fmt)
    src = RosbagSource(path)
    assert src.world_frame == "map" and src.camera_frame == "camera_color_optical_frame"
    back = list(src)
    assert len(back) == 2
    for orig, got in zip(frames, back, strict=True):
        np.testing.assert_allclose(got.T_world_camera, orig.T_world_camera, atol=1e-9)
        np.testing.assert_array_equal(got.color, orig.color)
        valid = np.isfinite(orig.depth_m) & (orig.depth_m < 65.0)
        np.testing.assert_allclose(got.depth_m[valid], orig.depth_m[valid], atol=5.1e-4)
        assert got.intrinsics == orig.intrinsics


@pytest.mark.parametrize("depth_encoding", ["16UC1", "32FC1"])
def test_compressed_streams(tmp_path, depth_encoding):
    """image_transport's compressed (PNG/JPEG) color and compressedDepth (PNG) depth."""
    path = _bag(
        tmp_path,
        compressed_color="png",
        compressed_depth=True,
        only_compressed=True,
        depth_encoding=depth_encoding,
    )
    src = RosbagSource(path)
    assert src.color_topic == "/camera/color/image_raw/compressed"
    assert src.depth_topic == "/camera/aligned_depth_to_color/image_raw/compressedDepth"
    assert src.info_topic == "/camera/color/camera_info"
    frames = list(src)
    assert len(frames) == len(TIMES_S)
    np.testing.assert_array_equal(frames[2].color, color_image(2))  # PNG is lossless
    expected = floor_depth_m(T_world_camera(TIMES_S[2] + 0.004))
    # 16UC1: whole mm; 32FC1: quantized inverse depth (coarser far away), as the transport.
    tol = 5.1e-4 if depth_encoding == "16UC1" else 2e-3
    valid = np.isfinite(expected) & (expected < 8.0)
    np.testing.assert_allclose(frames[2].depth_m[valid], expected[valid], atol=tol)


def test_raw_stream_preferred_over_its_compressed_copy(tmp_path):
    path = _bag(tmp_path, compressed_color="jpeg", compressed_depth=True)
    src = RosbagSource(path)
    assert src.color_topic == "/camera/color/image_raw"
    assert src.depth_topic == "/camera/aligned_depth_to_color/image_raw"
    jpeg = RosbagSource(path, color_topic="/camera/color/image_raw/compressed")
    frame = next(iter(jpeg))
    diff = np.abs(frame.color.astype(int) - color_image(0).astype(int))
    assert diff.mean() < 8.0  # lossy, but the same image
