"""Exact RGB-D test frames from geometry: a z = 0 floor and axis-aligned boxes in the
world frame, ray cast analytically (no noise, no sensor model)."""

from __future__ import annotations

import numpy as np

from fallguard.frame import CameraIntrinsics, Frame
from fallguard.geometry import head_camera_pose

KINECT = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)


def box(center_xy, size_lwh, z0=0.0):
    """World-axis box standing at height z0: (min corner, max corner)."""
    cx, cy = center_xy
    length, width, height = size_lwh
    return (
        np.array([cx - length / 2, cy - width / 2, z0]),
        np.array([cx + length / 2, cy + width / 2, z0 + height]),
    )


def render(boxes=(), height_m=1.0, pitch_deg=45.0, floor=True, T=None, K=KINECT):
    """Frame (depth exact, NaN where nothing is hit) and an instance map (0 floor/none,
    i for the i-th box, 1-based)."""
    T = head_camera_pose(height_m, pitch_deg) if T is None else T
    v, u = np.mgrid[0 : K.height_px, 0 : K.width_px].astype(np.float64)
    rays_c = np.stack([(u - K.cx_px) / K.fx_px, (v - K.cy_px) / K.fy_px, np.ones_like(u)], -1)
    rays_w = rays_c @ T[:3, :3].T
    o = T[:3, 3]
    t_best = np.full(u.shape, np.inf)
    ids = np.zeros(u.shape, dtype=np.int32)
    if floor:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -o[2] / rays_w[..., 2]
        hit = np.isfinite(t) & (t > 0)
        t_best[hit] = t[hit]
    for i, (lo, hi) in enumerate(boxes, start=1):
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (lo - o) / rays_w
            t2 = (hi - o) / rays_w
        tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
        tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
        hit = (tmax >= tmin) & (tmin > 0) & (tmin < t_best)
        t_best[hit] = tmin[hit]
        ids[hit] = i
    depth = np.where(np.isfinite(t_best), t_best, np.nan).astype(np.float32)  # z of ray = t
    color = np.full((K.height_px, K.width_px, 3), 128, dtype=np.uint8)
    color[ids > 0] = (200, 40, 40)
    return Frame(color=color, depth_m=depth, intrinsics=K, T_world_camera=T), ids
