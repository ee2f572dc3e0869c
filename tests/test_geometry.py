from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fallguard import CameraIntrinsics
from fallguard.geometry import (
    backproject,
    backproject_pixels,
    camera_height_and_pitch,
    head_camera_pose,
    intersect_ray_plane,
    invert_transform,
    pixel_on_plane,
    project,
    transform_plane,
    transform_points,
)

K = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)


@settings(max_examples=200, deadline=None)
@given(
    u=st.floats(0, 639),
    v=st.floats(0, 479),
    z=st.floats(0.1, 10.0),
)
def test_project_backproject_round_trip(u, v, z):
    p = backproject_pixels(u, v, z, K)
    uv = project(p, K)
    assert np.allclose(uv, [u, v], atol=1e-6)
    assert np.isclose(p[2], z)


@settings(max_examples=100, deadline=None)
@given(
    x=st.floats(-3, 3),
    y=st.floats(-3, 3),
    z=st.floats(0.2, 8),
)
def test_backproject_of_projection(x, y, z):
    uv = project(np.array([x, y, z]), K)
    p = backproject_pixels(uv[0], uv[1], z, K)
    assert np.allclose(p, [x, y, z], atol=1e-9)


def test_backproject_image_matches_pinhole_and_keeps_nan():
    depth = np.full((480, 640), 2.0, np.float32)
    depth[0, 0] = np.nan
    pts = backproject(depth, K)
    assert pts.shape == (480, 640, 3)
    assert np.isnan(pts[0, 0]).all()
    assert np.allclose(pts[239, 319], [-0.5 * 2 / 525, -0.5 * 2 / 525, 2.0], atol=1e-6)
    assert np.allclose(pts[100, 600, 0], (600 - 319.5) * 2 / 525, atol=1e-5)


def test_project_behind_camera_is_nan():
    assert np.isnan(project(np.array([0.0, 0.0, -1.0]), K)).all()


@settings(max_examples=50, deadline=None)
@given(height=st.floats(0.5, 1.5), pitch=st.floats(5, 85), yaw=st.floats(-180, 180))
def test_head_pose_is_rigid_and_implies_its_height_and_pitch(height, pitch, yaw):
    T = head_camera_pose(height, pitch, x_m=0.3, y_m=-0.2, yaw_deg=yaw)
    R = T[:3, :3]
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.isclose(np.linalg.det(R), 1.0)
    assert np.allclose(invert_transform(T) @ T, np.eye(4), atol=1e-9)
    # The world floor z = 0 seen from the camera.
    n_cam, d_cam = transform_plane(invert_transform(T), np.array([0, 0, 1.0]), 0.0)
    h, p = camera_height_and_pitch(n_cam, d_cam)
    assert np.isclose(h, height, atol=1e-9)
    assert np.isclose(p, pitch, atol=1e-6)


def test_pixel_ray_meets_floor_where_the_point_projects():
    T_world_camera = head_camera_pose(1.1, 40.0)
    T_camera_world = invert_transform(T_world_camera)
    p_world = np.array([1.5, 0.2, 0.0])
    p_cam = transform_points(T_camera_world, p_world)
    u, v = project(p_cam, K)
    n_cam, d_cam = transform_plane(T_camera_world, np.array([0, 0, 1.0]), 0.0)
    hit = pixel_on_plane(u, v, K, n_cam, d_cam)
    assert hit is not None
    assert np.allclose(transform_points(T_world_camera, hit), p_world, atol=1e-9)


def test_ray_parallel_or_behind_gives_none():
    n, d = np.array([0, 0, 1.0]), 0.0
    assert intersect_ray_plane(np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), n, d) is None
    assert intersect_ray_plane(np.array([0, 0, 1.0]), np.array([0, 0, 1.0]), n, d) is None
