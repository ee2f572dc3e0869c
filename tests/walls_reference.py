"""The wall search written the plain way, as the reference of ``fallguard.depth.walls``.

Every hypothesis scored on every point in one (K, M) array, ``np.percentile`` for the
heights, the search stopped only when fewer than ``min_inliers`` points are left. The
optimised search must return the same surfaces (the same floats) on any input.
"""

from __future__ import annotations

import numpy as np

from fallguard.depth.config import DepthConfig
from fallguard.depth.types import FloorPlane
from fallguard.depth.walls import VerticalSurface, WallConfig, _longest_run
from fallguard.frame import CameraIntrinsics
from fallguard.geometry import backproject_pixels, floor_basis


def reference_vertical_surfaces(
    depth_m: np.ndarray,
    intrinsics: CameraIntrinsics,
    floor: FloorPlane,
    cfg: WallConfig,
    dcfg: DepthConfig,
) -> list[VerticalSurface]:
    if not cfg.enabled or not floor.found:
        return []
    depth = np.asarray(depth_m, dtype=np.float64)
    h, w = depth.shape
    stride = max(1, round(float(np.sqrt(h * w / max(cfg.sample_points, 1)))))
    ys, xs = np.mgrid[stride // 2 : h : stride, stride // 2 : w : stride]
    z = depth[ys, xs]
    ok = np.isfinite(z) & (z > 0)
    pts = backproject_pixels(xs[ok], ys[ok], z[ok], intrinsics)
    n = np.asarray(floor.normal_camera, dtype=np.float64)
    height = pts @ n + floor.offset_camera_m
    keep = (height >= cfg.min_candidate_height_m) & (height <= cfg.max_height_m)
    keep &= np.sqrt((pts * pts).sum(1)) <= cfg.max_range_m
    pts, height = pts[keep], height[keep]
    e1, e2 = floor_basis(n)
    xy = np.stack([pts @ e1, pts @ e2], axis=1)
    tol = cfg.inlier_k_sigma * dcfg.sigma_z_m(pts[:, 2]) + cfg.inlier_min_m
    rng = np.random.default_rng(cfg.seed)
    out: list[VerticalSurface] = []
    alive = np.ones(len(pts), dtype=bool)
    for _ in range(cfg.max_attempts):
        if len(out) >= cfg.max_surfaces or alive.sum() < cfg.min_inliers:
            break
        idx = np.flatnonzero(alive)
        pairs = rng.integers(0, len(idx), size=(cfg.hypotheses, 2))
        a, b = xy[idx[pairs[:, 0]]], xy[idx[pairs[:, 1]]]
        d = b - a
        norm = np.hypot(d[:, 0], d[:, 1])
        good = norm > cfg.min_length_m * 0.25
        if not good.any():
            break
        a, d = a[good], d[good] / norm[good, None]
        nx, ny = -d[:, 1:2], d[:, 0:1]
        c = nx * a[:, 0:1] + ny * a[:, 1:2]
        pxy = xy[idx]
        inl = np.abs(nx * pxy[None, :, 0] + ny * pxy[None, :, 1] - c) <= tol[idx][None, :]
        members = idx[inl[int(np.argmax(inl.sum(1)))]]
        if len(members) < cfg.min_inliers:
            break
        centre = xy[members].mean(0)
        _, _, vt = np.linalg.svd(xy[members] - centre, full_matrices=False)
        direction, normal = vt[0], np.array([-vt[0][1], vt[0][0]])
        members = idx[np.abs((xy[idx] - centre) @ normal) <= tol[idx]]
        alive[members] = False
        lo, hi, run = _longest_run((xy[members] - centre) @ direction, cfg.max_gap_m)
        members = members[run]
        bottom, top = (float(v) for v in np.percentile(height[members], [2, 98]))
        if hi - lo < cfg.min_length_m or top - bottom < cfg.min_height_m:
            continue
        if bottom > cfg.max_foot_height_m:
            continue
        if -centre @ normal < 0:
            normal = -normal
        resid = (xy[members] - centre) @ normal
        out.append(
            VerticalSurface(
                origin_camera_m=centre[0] * e1 + centre[1] * e2 - floor.offset_camera_m * n,
                direction_camera=direction[0] * e1 + direction[1] * e2,
                normal_camera=normal[0] * e1 + normal[1] * e2,
                start_m=lo,
                end_m=hi,
                bottom_height_m=bottom,
                top_height_m=top,
                residual_m=float(1.4826 * np.median(np.abs(resid - np.median(resid)))),
                n_points=len(members),
            )
        )
    out.sort(key=lambda s: -s.length_m)
    return out
