"""Color and depth image readers: values, conversions, and one clear error per bad input."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from fallguard.errors import InputError
from fallguard.frame import CameraIntrinsics
from fallguard.io.camera_file import write_camera_json
from fallguard.io.images import read_color, read_depth_png, read_rgbd_pair

K = CameraIntrinsics(100.0, 100.0, 31.5, 23.5, 64, 48)


def _rgb(h=48, w=64, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)


def _write_rgb(path, rgb):
    assert cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    return path


def _depth_raw(h=48, w=64):
    raw = np.full((h, w), 1500, dtype=np.uint16)
    raw[:, : w // 2] = 750
    raw[0, 0] = 0
    return raw


def test_color_png_is_rgb_exact(tmp_path):
    rgb = _rgb()
    out = read_color(_write_rgb(tmp_path / "a_color.png", rgb))
    assert out.dtype == np.uint8
    assert np.array_equal(out, rgb)


def test_color_jpeg_gray_and_alpha(tmp_path):
    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[..., 0] = 200  # pure red survives JPEG roughly
    out = read_color(_write_rgb(tmp_path / "a_color.jpg", rgb))
    assert out.shape == (48, 64, 3)
    assert abs(int(out[24, 32, 0]) - 200) < 8 and out[24, 32, 2] < 10
    gray = np.arange(48 * 64, dtype=np.uint16).reshape(48, 64) % 256
    cv2.imwrite(str(tmp_path / "g.png"), gray.astype(np.uint8))
    g = read_color(tmp_path / "g.png")
    assert g.shape == (48, 64, 3) and np.array_equal(g[..., 1], gray)
    bgra = np.dstack([np.full((48, 64), 10), np.full((48, 64), 20), np.full((48, 64), 30)] * 1)
    bgra = np.dstack([bgra, np.full((48, 64), 255)]).astype(np.uint8)
    cv2.imwrite(str(tmp_path / "a.png"), bgra)
    assert read_color(tmp_path / "a.png")[0, 0].tolist() == [30, 20, 10]


def test_depth_scale_and_invalid(tmp_path):
    cv2.imwrite(str(tmp_path / "d.png"), _depth_raw())
    d = read_depth_png(tmp_path / "d.png", 0.001)
    assert d.dtype == np.float32 and d.shape == (48, 64)
    assert np.isnan(d[0, 0])
    assert d[5, 0] == np.float32(0.75) and d[5, 40] == np.float32(1.5)
    d5000 = read_depth_png(tmp_path / "d.png", 1 / 5000)
    assert np.isclose(d5000[5, 40], 0.3)


def test_depth_rejects_8bit_and_3channel(tmp_path):
    cv2.imwrite(str(tmp_path / "d8.png"), np.full((48, 64), 9, np.uint8))
    with pytest.raises(InputError) as info:
        read_depth_png(tmp_path / "d8.png")
    assert str(info.value) == (
        f"{tmp_path / 'd8.png'}: depth must be a 16-bit single-channel PNG, got 8-bit 1-channel"
    )
    cv2.imwrite(str(tmp_path / "d3.png"), np.full((48, 64, 3), 900, np.uint16))
    with pytest.raises(InputError, match="got 16-bit 3-channel"):
        read_depth_png(tmp_path / "d3.png")
    _write_rgb(tmp_path / "d.jpg", _rgb())
    with pytest.raises(InputError, match="lossy JPEG cannot hold depth"):
        read_depth_png(tmp_path / "d.jpg")


def test_depth_scale_must_be_positive(tmp_path):
    cv2.imwrite(str(tmp_path / "d.png"), _depth_raw())
    with pytest.raises(InputError, match="depth scale must be a positive number"):
        read_depth_png(tmp_path / "d.png", 0.0)


def test_missing_files(tmp_path):
    with pytest.raises(InputError) as info:
        read_color(tmp_path / "x_color.png")
    assert str(info.value) == f"{tmp_path / 'x_color.png'}: color image not found"
    with pytest.raises(InputError, match="depth image not found"):
        read_depth_png(tmp_path / "x_depth.png")
    with pytest.raises(InputError, match="color image is not a regular file"):
        read_color(tmp_path)


@pytest.mark.parametrize("keep", [0.3, 0.6, 0.95])
def test_truncated_png(tmp_path, keep):
    _write_rgb(tmp_path / "full.png", _rgb())
    data = (tmp_path / "full.png").read_bytes()
    (tmp_path / "cut_color.png").write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(InputError) as info:
        read_color(tmp_path / "cut_color.png")
    assert str(info.value).startswith(f"{tmp_path / 'cut_color.png'}: truncated PNG")
    cv2.imwrite(str(tmp_path / "d.png"), _depth_raw())
    data = (tmp_path / "d.png").read_bytes()
    (tmp_path / "cut_depth.png").write_bytes(data[: int(len(data) * keep)])
    with pytest.raises(InputError, match="truncated PNG"):
        read_depth_png(tmp_path / "cut_depth.png")


def test_corrupt_png_and_truncated_jpeg(tmp_path):
    _write_rgb(tmp_path / "full.png", _rgb())
    data = bytearray((tmp_path / "full.png").read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte inside the image data
    (tmp_path / "bad.png").write_bytes(bytes(data))
    with pytest.raises(InputError, match="corrupt PNG: CRC mismatch in chunk b'IDAT'"):
        read_color(tmp_path / "bad.png")
    _write_rgb(tmp_path / "full.jpg", _rgb())
    data = (tmp_path / "full.jpg").read_bytes()
    (tmp_path / "cut.jpg").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="truncated JPEG"):
        read_color(tmp_path / "cut.jpg")
    (tmp_path / "text.png").write_text("hello")
    with pytest.raises(InputError, match="not a PNG or JPEG image"):
        read_color(tmp_path / "text.png")


def test_rgbd_pair(tmp_path):
    rgb = _rgb()
    _write_rgb(tmp_path / "s_color.png", rgb)
    cv2.imwrite(str(tmp_path / "s_depth.png"), _depth_raw())
    cam = write_camera_json(tmp_path / "camera.json", K, 0.002)
    T = np.eye(4)
    T[2, 3] = 1.1
    f = read_rgbd_pair(tmp_path / "s_color.png", tmp_path / "s_depth.png", cam, T_world_camera=T)
    assert f.frame_id == "s"
    assert f.intrinsics == K
    assert np.array_equal(f.color, rgb)
    assert f.depth_m[5, 40] == np.float32(3.0)  # camera file's 0.002 m per unit
    assert np.array_equal(f.T_world_camera, T)
    f2 = read_rgbd_pair(tmp_path / "s_color.png", tmp_path / "s_depth.png", K, 0.001, "x")
    assert f2.depth_m[5, 40] == np.float32(1.5) and f2.frame_id == "x"
    f3 = read_rgbd_pair(tmp_path / "s_color.png", None, K)
    assert f3.depth_m is None


def test_rgbd_pair_size_mismatch(tmp_path):
    _write_rgb(tmp_path / "s_color.png", _rgb())
    cv2.imwrite(str(tmp_path / "s_depth.png"), _depth_raw(24, 32))
    with pytest.raises(InputError) as info:
        read_rgbd_pair(tmp_path / "s_color.png", tmp_path / "s_depth.png", K)
    assert str(info.value) == (
        f"{tmp_path / 's_depth.png'}: depth is 32x24 but color s_color.png is 64x48"
    )
    cv2.imwrite(str(tmp_path / "s_depth.png"), _depth_raw())
    cam = write_camera_json(tmp_path / "camera.json", K.scaled(2.0), None)
    expected = r"camera\.json: camera is 128x96 but s_color\.png is 64x48"
    with pytest.raises(InputError, match=expected):
        read_rgbd_pair(tmp_path / "s_color.png", tmp_path / "s_depth.png", cam)
