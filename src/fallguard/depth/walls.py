"""Large vertical surfaces (walls, cabinet fronts, door frames) found in the depth.

A vertical surface is a plane that holds the floor's normal, so seen from above it is a
line: the depth's points between ``min_height_m`` and ``max_height_m`` above the floor,
sampled on a coarse pixel grid, are projected on the floor plane and lines are found
there by RANSAC (two points per hypothesis from a seeded generator, all hypotheses scored
in one numpy pass over blocks of them). A line is a surface when its inliers (within
``inlier_k_sigma`` depth-noise sigmas plus ``inlier_min_m`` of it) form one contiguous run
at least ``min_length_m`` long along it and ``min_height_m`` tall above the floor; its
inliers are removed and the next one is sought, up to ``max_surfaces``. A surface that
runs off the image's top edge is taller than it is seen: a camera pitched to the floor
sees the far wall's foot as a strip along the top of the image. It is a surface when it
is ``cut_min_height_m`` tall and ``cut_min_length_m`` long (longer than the things on a
floor). The search stops as soon as the points left cannot hold a surface (too few, too
little height span, no foot, too short an extent), which changes no result.

Pure: depth and floor in, :class:`VerticalSurface` out. The rules use them without a map
("part of a wall", "furniture by the wall"); the pipeline times the search as ``walls``
(``fallguard bench pipeline``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fallguard.depth.config import DepthConfig
from fallguard.depth.types import FloorPlane
from fallguard.frame import CameraIntrinsics
from fallguard.geometry import backproject_pixels, floor_basis


@dataclass(frozen=True)
class WallConfig:
    """Parameters of the vertical-surface search (``[walls]`` of the pipeline config).

    Attributes
    ----------
    enabled : bool
        Search at all (off: the wall rules have nothing to use).
    sample_points : int
        About this many depth pixels are sampled (an even grid): 3000 still put 60+
        samples on a 0.5 m x 0.5 m surface facing the camera at 2.5 m.
    hypotheses : int
        RANSAC line hypotheses per surface.
    seed : int
        Seed of the hypothesis sampler (results are reproducible).
    min_height_m : float
        Least height above the floor of a surface's span (bottom to top of its inliers).
    min_candidate_height_m : float
        Points lower than this above the floor (the floor and its noise) are not
        candidates.
    max_foot_height_m : float
        A surface meets the floor: its lowest inliers are at most this high (a chair's
        back or a table's apron, held up by legs, is not a wall).
    max_height_m : float
        Points above this (ceilings, lamps) are not candidates.
    max_range_m : float
        Points farther from the camera are not candidates: there the depth noise (5 cm
        at 6 m) makes a fat line of any clutter, and the rules rule out what is that far.
    min_length_m : float
        Least horizontal length of a surface: a door jamb's face (0.1-0.2 m) is not a
        wall, it is judged as a tall thin structure by the rules.
    top_edge_px : float
        A surface whose inliers reach this close to the image's top edge (pixels) runs
        off the view: its top is where the view ends.
    cut_min_height_m, cut_min_length_m : float
        Such a surface's least height span and length: a wall's foot seen in two rows of
        the sampling grid (a camera 1 m up, pitched 40 deg down, sees a wall 3 m ahead up
        to 0.17 m, in samples 0.09-0.14 m above the floor), and longer than a trip hazard
        is wide (shoes, books, boxes and toys are under 0.6 m; a thing as long as a wall's
        foot in view is furniture or structure).
    inlier_k_sigma, inlier_min_m : float
        A point is on a line within ``k * sigma_z(z) + inlier_min_m`` (a cabinet front's
        handles and a skirting board stand out 1-2 cm).
    max_gap_m : float
        Inliers farther apart than this along the line are two surfaces; the longest run
        is kept (a line through a wall and a distant collinear shelf).
    min_inliers : int
        A surface holds at least this many sampled points.
    max_surfaces : int
        Surfaces kept per frame.
    max_attempts : int
        Lines tried per frame, kept or not (bounds the time on cluttered frames).
    """

    enabled: bool = True
    sample_points: int = 3000
    hypotheses: int = 128
    seed: int = 0
    min_height_m: float = 0.5
    min_candidate_height_m: float = 0.04
    max_foot_height_m: float = 0.2
    max_height_m: float = 2.5
    max_range_m: float = 4.5
    min_length_m: float = 0.4
    top_edge_px: float = 8.0
    cut_min_height_m: float = 0.05
    cut_min_length_m: float = 0.8
    inlier_k_sigma: float = 3.0
    inlier_min_m: float = 0.02
    max_gap_m: float = 0.25
    min_inliers: int = 60
    max_surfaces: int = 4
    max_attempts: int = 8


@dataclass(frozen=True)
class VerticalSurface:
    """One vertical plane segment, in the camera frame.

    Attributes
    ----------
    origin_camera_m : ndarray, shape (3,), float64
        A point of the surface on the floor plane (its foot line), at ``along = 0``.
    direction_camera : ndarray, shape (3,), float64
        Unit vector along the surface, parallel to the floor.
    normal_camera : ndarray, shape (3,), float64
        Unit horizontal normal of the surface, pointing towards the camera's side.
    start_m, end_m : float
        The surface's extent along ``direction_camera`` from the origin (m).
    bottom_height_m, top_height_m : float
        Lowest and highest inlier above the floor (2nd and 98th percentiles).
    residual_m : float
        Robust spread (1.4826 MAD) of the inliers' distances to the plane.
    n_points : int
        Sampled points on it.
    cut_by_view : bool
        Its inliers reach the image's top edge: ``top_height_m`` is where the view ends.
    """

    origin_camera_m: np.ndarray
    direction_camera: np.ndarray
    normal_camera: np.ndarray
    start_m: float
    end_m: float
    bottom_height_m: float
    top_height_m: float
    residual_m: float
    n_points: int
    cut_by_view: bool = False

    @property
    def length_m(self) -> float:
        return self.end_m - self.start_m

    def distance_m(self, points_camera_m: np.ndarray) -> np.ndarray:
        """Signed distance (m) of camera points (N, 3) from the plane, positive on the
        camera's side, shape (N,)."""
        d_m: np.ndarray = (np.asarray(points_camera_m) - self.origin_camera_m) @ self.normal_camera
        return d_m

    def along_m(self, points_camera_m: np.ndarray) -> np.ndarray:
        """Position (m) of camera points (N, 3) along the surface, shape (N,)."""
        d_m: np.ndarray = (
            np.asarray(points_camera_m) - self.origin_camera_m
        ) @ self.direction_camera
        return d_m


def _sample(depth_m: np.ndarray, intr: CameraIntrinsics, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Camera points (M, 3) of the valid depth on an even grid of about ``n`` pixels, and
    their pixel rows (M,)."""
    h, w = depth_m.shape
    stride = max(1, round(float(np.sqrt(h * w / max(n, 1)))))
    ys, xs = np.mgrid[stride // 2 : h : stride, stride // 2 : w : stride]
    # Sampled before the float64 cast: only the grid's pixels are converted.
    z = np.asarray(depth_m[stride // 2 :: stride, stride // 2 :: stride], dtype=np.float64)
    ok = np.isfinite(z) & (z > 0)
    return backproject_pixels(xs[ok], ys[ok], z[ok], intr), ys[ok]


def _longest_run(along: np.ndarray, max_gap_m: float) -> tuple[float, float, np.ndarray]:
    """(start, end, member mask) of the longest run of sorted positions without a gap."""
    order = np.argsort(along)
    s = along[order]
    breaks = np.flatnonzero(np.diff(s) > max_gap_m)
    starts = np.concatenate([[0], breaks + 1])
    ends = np.concatenate([breaks, [len(s) - 1]])
    k = int(np.argmax(s[ends] - s[starts]))
    lo, hi = float(s[starts[k]]), float(s[ends[k]])
    return lo, hi, (along >= lo) & (along <= hi)


def _hypotheses(
    rng: np.random.Generator, xy: np.ndarray, cfg: WallConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``cfg.hypotheses`` lines through pairs of the points ``xy`` (M, 2) drawn by
    ``rng``, pairs closer than a quarter of ``min_length_m`` dropped: unit normals
    ``nx``, ``ny`` and offsets ``c`` (m) of ``nx * x + ny * y = c``, shape (K,) each;
    None when no pair is far enough apart."""
    pairs = rng.integers(0, len(xy), size=(cfg.hypotheses, 2))
    a, b = xy[pairs[:, 0]], xy[pairs[:, 1]]
    d = b - a
    norm = np.hypot(d[:, 0], d[:, 1])
    good = norm > cfg.min_length_m * 0.25
    if not good.any():
        return None
    a, d = a[good], d[good] / norm[good, None]
    nx, ny = -d[:, 1], d[:, 0]
    return nx, ny, nx * a[:, 0] + ny * a[:, 1]


#: Hypotheses scored per block: a block's (rows, points) buffers stay in the CPU cache.
_SCORE_BLOCK_ROWS = 32


def _inlier_counts(
    nx: np.ndarray, ny: np.ndarray, c: np.ndarray, pxy: np.ndarray, tol_m: np.ndarray
) -> np.ndarray:
    """Points within ``tol_m`` of each line ``nx * x + ny * y = c``.

    Parameters
    ----------
    nx, ny, c : ndarray, shape (K,), float64
        The lines' unit normals and offsets (m).
    pxy : ndarray, shape (M, 2), float64
        Points on the floor plane (m).
    tol_m : ndarray, shape (M,), float64
        Each point's inlier distance (m).

    Returns
    -------
    ndarray, shape (K,), int64: inliers per line, the same as ``(np.abs(nx[:, None] *
    x + ny[:, None] * y - c[:, None]) <= tol_m).sum(1)`` (same operations, in blocks of
    rows into reused buffers).
    """
    k, m = len(c), len(pxy)
    x, y = np.ascontiguousarray(pxy[:, 0]), np.ascontiguousarray(pxy[:, 1])
    counts = np.empty(k, dtype=np.int64)
    rows = min(k, _SCORE_BLOCK_ROWS)
    dist = np.empty((rows, m))
    term = np.empty((rows, m))
    inside = np.empty((rows, m), dtype=bool)
    for r0 in range(0, k, rows):
        r1 = min(k, r0 + rows)
        dd, tt, ii = dist[: r1 - r0], term[: r1 - r0], inside[: r1 - r0]
        np.multiply(nx[r0:r1, None], x, out=dd)
        np.multiply(ny[r0:r1, None], y, out=tt)
        dd += tt
        dd -= c[r0:r1, None]
        np.abs(dd, out=dd)
        np.less_equal(dd, tol_m, out=ii)
        counts[r0:r1] = np.count_nonzero(ii, axis=1)
    return counts


def _can_hold_surface(
    xy: np.ndarray, height_m: np.ndarray, row_px: np.ndarray, cfg: WallConfig
) -> bool:
    """Whether the points still sought, ``xy`` (M, 2) on the floor plane with their
    ``height_m`` and pixel rows ``row_px`` (M,), can hold one more surface.

    Necessary conditions only (a surface is a subset of them): enough points with one
    low enough to be a foot, and either a height span of ``min_height_m`` and a bounding
    box whose diagonal reaches ``min_length_m``, or (a surface cut by the view) a point at
    the image's top edge, a span of ``cut_min_height_m`` and a diagonal of
    ``cut_min_length_m``. When they fail no later line can be kept, so the search stops
    there without changing its result.
    """
    if len(xy) < cfg.min_inliers:
        return False
    low = float(height_m.min())
    if low > cfg.max_foot_height_m:
        return False
    rise = float(height_m.max()) - low
    span = xy.max(0) - xy.min(0)
    diagonal = float(np.hypot(span[0], span[1]))
    if rise >= cfg.min_height_m and diagonal >= cfg.min_length_m:
        return True
    at_top = len(row_px) > 0 and float(row_px.min()) <= cfg.top_edge_px
    return at_top and rise >= cfg.cut_min_height_m and diagonal >= cfg.cut_min_length_m


def _percentiles(values: np.ndarray, q_percent: tuple[float, ...]) -> list[float]:
    """``np.percentile(values, q_percent)`` (method "linear"), the same floats.

    Written out because numpy's general path costs more than the wall search's other
    steps on a line's few hundred points: a partition at the neighbours of each virtual
    index ``(n - 1) q``, then numpy's two-sided interpolation (from the lower value below
    a fraction of 0.5, from the upper one from 0.5 on).
    """
    n = len(values)
    below: list[int] = []
    fractions: list[float] = []
    for q in q_percent:
        virtual = (n - 1) * (q / 100)
        k = min(int(np.floor(virtual)), n - 1)
        below.append(k)
        fractions.append(virtual - k)
    part = np.partition(values, sorted({i for k in below for i in (k, min(k + 1, n - 1))}))
    out = []
    for k, t in zip(below, fractions, strict=True):
        if k >= n - 1:
            out.append(float(part[n - 1]))
            continue
        a, b = float(part[k]), float(part[k + 1])
        out.append(b - (b - a) * (1 - t) if t >= 0.5 else a + (b - a) * t)
    return out


@dataclass(frozen=True)
class _Candidates:
    """The sampled points that may lie on a surface, seen from above.

    Attributes
    ----------
    xy_m : ndarray, shape (M, 2), float64
        Positions on the floor plane, in the basis ``e1``, ``e2``.
    height_m : ndarray, shape (M,), float64
        Heights above the floor.
    tol_m : ndarray, shape (M,), float64
        Each point's inlier distance (its depth's noise).
    row_px : ndarray, shape (M,), int
        Each point's pixel row.
    e1, e2 : ndarray, shape (3,), float64
        The floor plane's basis in the camera frame.
    """

    xy_m: np.ndarray
    height_m: np.ndarray
    tol_m: np.ndarray
    row_px: np.ndarray
    e1: np.ndarray
    e2: np.ndarray

    @classmethod
    def of(
        cls,
        pts: np.ndarray,
        rows_px: np.ndarray,
        floor: FloorPlane,
        cfg: WallConfig,
        dcfg: DepthConfig,
    ) -> _Candidates:
        """Of camera points ``pts`` (N, 3) at pixel rows ``rows_px`` (N,): those within
        the height and range limits."""
        n = np.asarray(floor.normal_camera, dtype=np.float64)
        height = pts @ n + floor.offset_camera_m
        keep = (height >= cfg.min_candidate_height_m) & (height <= cfg.max_height_m)
        keep &= np.sqrt((pts * pts).sum(1)) <= cfg.max_range_m
        pts, height = pts[keep], height[keep]
        e1, e2 = floor_basis(n)
        xy = np.stack([pts @ e1, pts @ e2], axis=1)
        tol = cfg.inlier_k_sigma * dcfg.sigma_z_m(pts[:, 2]) + cfg.inlier_min_m
        return cls(xy, height, tol, rows_px[keep], e1, e2)

    def surface(
        self,
        floor: FloorPlane,
        centre: np.ndarray,
        direction: np.ndarray,
        members: np.ndarray,
        extent_m: tuple[float, float, float, float],
        cut_by_view: bool = False,
    ) -> VerticalSurface:
        """The surface of the line through ``centre`` (2,) along the unit ``direction``
        (2,) held by the points ``members`` (indices), with ``extent_m`` = (start, end,
        bottom, top)."""
        normal = np.array([-direction[1], direction[0]])
        if -centre @ normal < 0:  # towards the camera, the origin seen from above
            normal = -normal
        e1, e2 = self.e1, self.e2
        n = np.asarray(floor.normal_camera, dtype=np.float64)
        resid = (self.xy_m[members] - centre) @ normal
        start, end, bottom, top = extent_m
        return VerticalSurface(
            # The foot of the line's centre on the floor plane.
            origin_camera_m=centre[0] * e1 + centre[1] * e2 - floor.offset_camera_m * n,
            direction_camera=direction[0] * e1 + direction[1] * e2,
            normal_camera=normal[0] * e1 + normal[1] * e2,
            start_m=start,
            end_m=end,
            bottom_height_m=bottom,
            top_height_m=top,
            residual_m=float(1.4826 * np.median(np.abs(resid - np.median(resid)))),
            n_points=len(members),
            cut_by_view=cut_by_view,
        )


def find_vertical_surfaces(
    depth_m: np.ndarray,
    intrinsics: CameraIntrinsics,
    floor: FloorPlane,
    config: WallConfig | None = None,
    depth_config: DepthConfig | None = None,
) -> list[VerticalSurface]:
    """The large vertical surfaces of a frame (see the module doc).

    Parameters
    ----------
    depth_m : ndarray, shape (H, W), float, metres (NaN or 0: invalid)
    intrinsics : the depth image's camera
    floor : the frame's floor plane; none found: no surfaces
    config : WallConfig (defaults)
    depth_config : DepthConfig, for the noise model ``sigma_z`` (defaults)

    Returns
    -------
    list of VerticalSurface, longest first.
    """
    cfg = config or WallConfig()
    dcfg = depth_config or DepthConfig()
    if not cfg.enabled or not floor.found:
        return []
    pts, rows = _sample(np.asarray(depth_m), intrinsics, cfg.sample_points)
    cand = _Candidates.of(pts, rows, floor, cfg, dcfg)
    xy, height, tol = cand.xy_m, cand.height_m, cand.tol_m
    rng = np.random.default_rng(cfg.seed)
    out: list[VerticalSurface] = []
    alive = np.ones(len(xy), dtype=bool)
    for _ in range(cfg.max_attempts):
        idx = np.flatnonzero(alive)
        pxy, ptol = xy[idx], tol[idx]
        full = len(out) >= cfg.max_surfaces
        if full or not _can_hold_surface(pxy, height[idx], cand.row_px[idx], cfg):
            break
        lines = _hypotheses(rng, pxy, cfg)
        if lines is None:
            break
        nx, ny, c = lines
        best = int(np.argmax(_inlier_counts(nx, ny, c, pxy, ptol)))
        on_best = np.abs(nx[best] * pxy[:, 0] + ny[best] * pxy[:, 1] - c[best]) <= ptol
        members = idx[on_best]
        if len(members) < cfg.min_inliers:
            break
        # Refine: the line through the inliers' mean along their main axis.
        centre = xy[members].mean(0)
        _, _, vt = np.linalg.svd(xy[members] - centre, full_matrices=False)
        direction, normal = vt[0], np.array([-vt[0][1], vt[0][0]])
        res = (pxy - centre) @ normal
        members = idx[np.abs(res) <= ptol]
        alive[members] = False  # not sought again, whether it makes a surface or not
        along = (xy[members] - centre) @ direction
        lo, hi, run = _longest_run(along, cfg.max_gap_m)
        if hi - lo < cfg.min_length_m:
            continue
        members = members[run]
        hs = height[members]
        bottom, top = _percentiles(hs, (2.0, 98.0))
        if bottom > cfg.max_foot_height_m:
            continue
        cut = bool(cand.row_px[members].min() <= cfg.top_edge_px)
        # Lower than min_height_m: only a surface running off the top of the view.
        low_cut = cut and top - bottom >= cfg.cut_min_height_m and hi - lo >= cfg.cut_min_length_m
        if top - bottom < cfg.min_height_m and not low_cut:
            continue
        extent = (lo, hi, bottom, top)
        out.append(cand.surface(floor, centre, direction, members, extent, cut))
    out.sort(key=lambda s: -s.length_m)
    return out
