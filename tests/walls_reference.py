"""The wall search written the plain way, as the reference of ``fallguard.depth.walls``.

Every hypothesis scored on every point in one (K, M) array, ``np.percentile`` for the
heights, the search stopped only when fewer than ``min_inliers`` points are left. The
optimised search must return the same surfaces (the same floats) on any input. The steps
the optimisation does not touch (the candidates' selection, the seeded hypotheses and the
surface built from a line) are the module's own.
"""

from __future__ import annotations

import numpy as np

from fallguard.depth.config import DepthConfig
from fallguard.depth.types import FloorPlane
from fallguard.depth.walls import (
    VerticalSurface,
    WallConfig,
    _Candidates,
    _hypotheses,
    _longest_run,
)
from fallguard.frame import CameraIntrinsics
from fallguard.geometry import backproject_pixels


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
    cand = _Candidates.of(pts, ys[ok], floor, cfg, dcfg)
    xy, height, tol = cand.xy_m, cand.height_m, cand.tol_m
    rng = np.random.default_rng(cfg.seed)
    out: list[VerticalSurface] = []
    alive = np.ones(len(xy), dtype=bool)
    for _ in range(cfg.max_attempts):
        if len(out) >= cfg.max_surfaces or alive.sum() < cfg.min_inliers:
            break
        idx = np.flatnonzero(alive)
        lines = _hypotheses(rng, xy[idx], cfg)
        if lines is None:
            break
        nx, ny, c = (v[:, None] for v in lines)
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
        # A surface running off the image's top edge may be lower, if long.
        cut = bool(cand.row_px[members].min() <= cfg.top_edge_px)
        tall = top - bottom >= cfg.min_height_m or (
            cut and top - bottom >= cfg.cut_min_height_m and hi - lo >= cfg.cut_min_length_m
        )
        if hi - lo < cfg.min_length_m or not tall:
            continue
        if bottom > cfg.max_foot_height_m:
            continue
        out.append(cand.surface(floor, centre, direction, members, (lo, hi, bottom, top), cut))
    out.sort(key=lambda s: -s.length_m)
    return out
