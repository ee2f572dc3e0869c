"""Organized PCD reading: encodings, packed colors, intrinsics fit, errors."""

from __future__ import annotations

import numpy as np
import pytest
from pypcd4 import Encoding, PointCloud

from fallguard.errors import InputError
from fallguard.frame import CameraIntrinsics
from fallguard.geometry import backproject
from fallguard.io.pcd import fit_intrinsics, pcd_to_frame, project_to_image, read_pcd, unpack_rgb

K = CameraIntrinsics(60.0, 61.0, 20.5, 14.0, 40, 30)


def _scene(seed=0):
    # Blocky values: random noise would not compress and pypcd4 would fall back to binary.
    rng = np.random.default_rng(seed)
    depth = np.kron(rng.uniform(0.4, 4.0, (6, 8)), np.ones((5, 5))).astype(np.float32)
    depth[3:6, 5:9] = np.nan  # no return
    rgb = np.kron(rng.integers(0, 256, (6, 8, 3)), np.ones((5, 5, 1))).astype(np.uint8)
    return depth, rgb


def _save(path, depth, rgb, field="rgb", encoding=Encoding.BINARY, organized=True):
    xyz = backproject(depth, K).reshape(-1, 3)
    packed = PointCloud.encode_rgb(rgb.reshape(-1, 3))  # float32 bits, alpha 0
    ptype = np.float32
    if field == "rgba":  # OpenNI grabbers: uint32 with alpha 255
        packed = packed.view(np.uint32) | np.uint32(0xFF000000)
        ptype = np.uint32
    pc = PointCloud.from_points(
        [xyz[:, 0], xyz[:, 1], xyz[:, 2], packed],
        ("x", "y", "z", field),
        (np.float32, np.float32, np.float32, ptype),
    )
    if organized:
        pc.metadata = pc.metadata.derive(width=depth.shape[1], height=depth.shape[0])
    pc.save(path, encoding=encoding)
    return path


@pytest.mark.parametrize(
    ("encoding", "field"),
    [
        (Encoding.BINARY, "rgb"),
        (Encoding.BINARY_COMPRESSED, "rgb"),
        (Encoding.ASCII, "rgba"),
        (Encoding.BINARY, "rgba"),
        (Encoding.BINARY_COMPRESSED, "rgba"),
        # ASCII + float rgb: pypcd4 writes the float with %.10f, which loses the packed
        # bits; PCL writes the integer form, tested in test_ascii_rgb_written_as_integer.
    ],
)
def test_encodings_and_color_fields(tmp_path, encoding, field):
    depth, rgb = _scene()
    path = _save(tmp_path / "c.pcd", depth, rgb, field, encoding)
    cloud = read_pcd(path)
    assert cloud.encoding == encoding.value and cloud.shape == (30, 40)
    assert np.array_equal(cloud.color, rgb)
    f = pcd_to_frame(path, K)
    assert np.array_equal(np.isnan(f.depth_m), np.isnan(depth))
    assert np.allclose(f.depth_m, depth, equal_nan=True, atol=1e-6)
    assert f.frame_id == "c"


def test_ascii_rgb_written_as_integer(tmp_path):
    # PCL >= 1.8 writes a TYPE F rgb column in ASCII as the integer of its bits.
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z rgb\n"
        "SIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 2\n"
        "VIEWPOINT 0 0 0 1 0 0 0\nPOINTS 4\nDATA ascii\n"
    )
    rows = [
        "-0.1 -0.1 1.0 4294901760",  # 0xFFFF0000: red with alpha 255
        "0.1 -0.1 1.0 4278255360",  # 0xFF00FF00: green
        "nan nan nan 4278190335",  # 0xFF0000FF: blue, no depth
        "0.1 0.1 1.0 16909060",  # 0x01020304
    ]
    path = tmp_path / "a.pcd"
    path.write_text(header + "\n".join(rows) + "\n")
    cloud = read_pcd(path)
    assert cloud.color.reshape(-1, 3).tolist() == [[255, 0, 0], [0, 255, 0], [0, 0, 255], [2, 3, 4]]
    assert np.isnan(cloud.xyz_m[1, 0, 2]) and cloud.xyz_m[0, 0, 2] == 1.0


def test_unpack_rgb():
    packed = np.array([0xFF102030, 0x00A0B0C0], dtype=np.uint32)
    assert unpack_rgb(packed).tolist() == [[16, 32, 48], [160, 176, 192]]
    assert unpack_rgb(packed.view(np.float32)).tolist() == [[16, 32, 48], [160, 176, 192]]


def test_fit_intrinsics_known_camera():
    depth, _ = _scene(1)
    fit = fit_intrinsics(backproject(depth, K))
    k = fit.intrinsics
    assert (k.width_px, k.height_px) == (40, 30)
    assert [k.fx_px, k.fy_px, k.cx_px, k.cy_px] == pytest.approx([60, 61, 20.5, 14], abs=1e-3)
    assert fit.rms_px < 1e-3 and fit.n_points == np.isfinite(depth).sum()


def test_fit_refuses_non_pinhole_cloud():
    depth, _ = _scene(2)
    xyz = backproject(depth, K)
    rng = np.random.default_rng(0)
    xyz[..., 0] += rng.normal(0, 0.05, xyz.shape[:2]).astype(np.float32)
    with pytest.raises(InputError, match="not a pinhole image grid"):
        fit_intrinsics(xyz, "x.pcd")
    with pytest.raises(InputError, match="only 0 valid points"):
        fit_intrinsics(np.full((30, 40, 3), np.nan, np.float32), "x.pcd")


def test_pcd_errors(tmp_path):
    with pytest.raises(InputError, match=r"nope\.pcd: PCD file not found"):
        read_pcd(tmp_path / "nope.pcd")
    depth, rgb = _scene()
    path = _save(tmp_path / "u.pcd", depth, rgb, organized=False)
    with pytest.raises(InputError, match=r"u\.pcd: PCD is not organized \(WIDTH 1200 HEIGHT 1\)"):
        read_pcd(path)
    path = _save(tmp_path / "t.pcd", depth, rgb, encoding=Encoding.BINARY_COMPRESSED)
    data = path.read_bytes()
    (tmp_path / "t.pcd").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError) as info:
        read_pcd(tmp_path / "t.pcd")
    assert str(info.value).startswith(f"{tmp_path / 't.pcd'}: unreadable PCD (")
    assert "\n" not in str(info.value)
    (tmp_path / "g.pcd").write_text("garbage\n")
    with pytest.raises(InputError, match="unreadable PCD"):
        read_pcd(tmp_path / "g.pcd")
    path = _save(tmp_path / "c.pcd", depth, rgb)
    with pytest.raises(InputError, match=r"cloud is 40x30 but the camera is 80x60"):
        pcd_to_frame(path, K.scaled(2.0))


def test_pcd_without_color(tmp_path):
    depth, _ = _scene()
    xyz = backproject(depth, K).reshape(-1, 3)
    pc = PointCloud.from_xyz_points(xyz)
    pc.metadata = pc.metadata.derive(width=40, height=30)
    pc.save(tmp_path / "x.pcd")
    f = pcd_to_frame(tmp_path / "x.pcd")
    assert f.meta["color_missing"] is True and not f.color.any()
    assert f.intrinsics.fx_px == pytest.approx(60.0, abs=1e-3)


def test_unorganized_cloud_projected_with_camera(tmp_path):
    depth, rgb = _scene(4)
    path = _save(tmp_path / "u.pcd", depth, rgb, field="rgba", organized=False)
    with pytest.raises(InputError, match="not organized"):
        pcd_to_frame(path)  # no camera: nothing to project with
    f = pcd_to_frame(path, K)
    assert f.meta["projected"] is True
    assert np.array_equal(np.isnan(f.depth_m), np.isnan(depth))
    assert np.allclose(f.depth_m, depth, equal_nan=True, atol=1e-6)
    valid = np.isfinite(depth)
    assert np.array_equal(f.color[valid], rgb[valid])


def test_projection_keeps_the_nearest_point():
    pts = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 1.0], [0.0, 0.0, 3.0], [9.0, 0.0, 1.0]])
    colors = np.array([[1, 1, 1], [2, 2, 2], [3, 3, 3], [4, 4, 4]], np.uint8)
    depth, color = project_to_image(pts, colors, K)
    v, u = round(K.cy_px), round(K.cx_px)
    assert depth[v, u] == 1.0 and color[v, u].tolist() == [2, 2, 2]
    assert np.isfinite(depth).sum() == 1  # the point at x = 9 m falls outside the image
