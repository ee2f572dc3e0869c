"""The depth path in one call: floor plane, floor removal, region growing, 3D objects.

``detect_obstacles(frame, config) -> (floor, objects)``. The floor is fitted and the
regions grown on a grid reduced by ``grid_stride_px`` (noise is averaged, and the
segmentation handles ``grid_stride_px**2`` times fewer pixels); object masks and all
object measurements are taken at full resolution. ``fallguard bench depth`` times the
whole path.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass, replace

import cv2
import numpy as np
from scipy import ndimage

from fallguard.depth.clean import hole_ramp_cells, speckles
from fallguard.depth.config import DepthConfig
from fallguard.depth.floor import (
    fit_floor_organized,
    floor_band,
    floor_margin_m,
    ray_dot_normal,
    valid_depth,
)
from fallguard.depth.local_floor import continues_floor, local_floors, rise_above_local_floor
from fallguard.depth.noise import (
    NoiseEstimator,
    fit_noise,
    measure_floor_noise,
    prior_noise,
    with_noise,
)
from fallguard.depth.segment import (
    block_mean_depth,
    grow_regions_with_partial,
    labelled_components,
    scratch,
)
from fallguard.depth.sensors import resolve_sensor
from fallguard.depth.types import DepthObject, FloorNoise, FloorPlane
from fallguard.frame import CameraIntrinsics, Frame
from fallguard.geometry import floor_basis, transform_points

# Top and bottom heights are robust percentiles: a few flying pixels at object borders
# must not set them.
_TOP_PERCENTILE = 98.0
_BOTTOM_PERCENTILE = 2.0
# The minimum-height test uses a percentile that depth noise barely moves: the 98th of a
# 2 cm book's top, at 3-4 mm noise, reads 2.7 cm; its 75th reads 2.2 cm.
_HEIGHT_TEST_PERCENTILE = 75.0
_PERCENTILES = (_BOTTOM_PERCENTILE, _HEIGHT_TEST_PERCENTILE, _TOP_PERCENTILE)
# Smallest segmentation grid side (pixels) that can hold a floor and an object, and the
# smallest image side (a 2x2-block grid of that side).
_MIN_GRID_SIDE_PX = 8
_MIN_IMAGE_SIDE_PX = 2 * _MIN_GRID_SIDE_PX

Box2D = tuple[slice, slice]


@dataclass(frozen=True)
class _Grid:
    """The reduced segmentation grid (``grid_stride_px`` = s).

    Attributes
    ----------
    depth_m : ndarray, shape (H // s, W // s), float32, metres
        Mean depth of each s x s block's valid pixels; NaN where fewer than half are valid.
    valid : ndarray, shape (H // s, W // s), bool
        Blocks with a finite ``depth_m``.
    straddle : ndarray, shape (H // s, W // s), bool
        Blocks across a depth jump (their mean lies between two surfaces).
    intrinsics : CameraIntrinsics
        The camera model of the grid.
    """

    depth_m: np.ndarray
    valid: np.ndarray
    straddle: np.ndarray
    intrinsics: CameraIntrinsics


@dataclass(frozen=True)
class _LabelCrop:
    """Region labels of the grid box that holds every region.

    Attributes
    ----------
    grid_labels : ndarray, shape (h, w), uint16 or int32
        Labels on the segmentation grid (0 none, 1..n regions), as ``grow_regions`` gives.
    row0_px, col0_px : int
        Full-resolution image position of the block of ``grid_labels[0, 0]``.
    """

    grid_labels: np.ndarray
    row0_px: int
    col0_px: int


@dataclass(frozen=True)
class _ObjectPixels:
    """The pixels of one region, and the sample its measurements are taken on.

    Attributes
    ----------
    box_mask : ndarray, shape (y1 - y0, x1 - x0), bool
        The region's pixels in the full-resolution box ``[y0, y1) x [x0, x1)`` of its
        grid cells (not yet the tight box).
    box_origin_px : (y0, x0)
    image_shape : (H, W)
    box_px : (x0, y0, x1, y1)
        Tight pixel box of ``mask``, inclusive-exclusive.
    n_points : int
        Pixels in ``mask``.
    sample_rows_px, sample_cols_px : ndarray, shape (N,), int64
        Image rows and columns of every k-th pixel in raster order (see
        ``DepthConfig.object_sample_points``).
    """

    box_mask: np.ndarray
    box_origin_px: tuple[int, int]
    image_shape: tuple[int, int]
    box_px: tuple[int, int, int, int]
    n_points: int
    sample_rows_px: np.ndarray
    sample_cols_px: np.ndarray

    def mask(self) -> np.ndarray:
        """The region's pixels in the whole image, shape (H, W), bool (made only for the
        regions that become objects: an image-sized array each)."""
        out = np.zeros(self.image_shape, dtype=bool)
        y0, x0 = self.box_origin_px
        out[y0 : y0 + self.box_mask.shape[0], x0 : x0 + self.box_mask.shape[1]] = self.box_mask
        return out


@dataclass(frozen=True)
class _Measurements:
    """What the sample of one object's pixels says about it (metres, floor frame).

    Attributes
    ----------
    centroid_camera_m : ndarray, shape (3,), float64
    centroid_world_m : ndarray, shape (3,), float64, or None without a pose
    extent_m : ndarray, shape (3,), float64
        Length and width of the footprint's minimum-area rectangle, and top - bottom.
    top_height_m, robust_top_height_m, bottom_height_m : float
        The 98th, 75th and 2nd height percentiles above the floor.
    footprint_area_m2 : float
        Area of the convex hull of the points projected on the floor.
    mean_color : ndarray, shape (3,), uint8 RGB
    min_detectable_height_m : float
        The smallest height depth tells from the floor at the object's depth.
    """

    centroid_camera_m: np.ndarray
    centroid_world_m: np.ndarray | None
    extent_m: np.ndarray
    top_height_m: float
    robust_top_height_m: float
    bottom_height_m: float
    footprint_area_m2: float
    mean_color: np.ndarray
    min_detectable_height_m: float


def _upsample_nearest(grid: np.ndarray, s: int, shape: tuple[int, int]) -> np.ndarray:
    """A (h, w) integer grid with each cell repeated over an s x s block, as a new (H, W)
    array of its dtype: cut to (H, W), and 0 in rows and columns beyond ``s * (h, w)``.

    When s cells fit in one unsigned integer (uint8 up to s = 8, uint16 up to s = 4),
    each cell is repeated along the row by widening it to s times its bytes (``value *
    0x0101...``) and the rows are then copied s times: several times cheaper than
    OpenCV's nearest resize on a whole frame.
    """
    hh, ww = grid.shape
    up: np.ndarray
    wide_bytes = grid.dtype.itemsize * s
    if s == 1:
        up = grid
    elif grid.dtype.kind == "u" and wide_bytes in (2, 4, 8):
        wtype = np.dtype(f"u{wide_bytes}")
        factor = sum(1 << (8 * grid.dtype.itemsize * i) for i in range(s))
        rows = np.multiply(grid, wtype.type(factor), dtype=wtype).view(grid.dtype)  # (h, s w)
        up = np.empty((s * hh, s * ww), dtype=grid.dtype)
        np.copyto(up.reshape(hh, s, s * ww), rows[:, None, :])
    elif grid.dtype in (np.uint8, np.uint16):
        up = cv2.resize(grid, (ww * s, hh * s), interpolation=cv2.INTER_NEAREST)
    else:
        up = np.repeat(np.repeat(grid, s, axis=0), s, axis=1)
    if up.shape == tuple(shape):
        return up if up is not grid else grid.copy()
    out = np.zeros(shape, dtype=grid.dtype)
    rows_n, cols_n = min(shape[0], up.shape[0]), min(shape[1], up.shape[1])
    out[:rows_n, :cols_n] = up[:rows_n, :cols_n]
    return out


def _segmentation_grid(
    frame: Frame, depth_m: np.ndarray, valid: np.ndarray, config: DepthConfig
) -> _Grid:
    """Block-mean depth grid of ``depth_m`` (H, W) float32 metres, ``valid`` (H, W) bool.

    The grid has ``(H // s, W // s)`` cells (a partial block at the border is dropped), so
    its intrinsics take that size, not the rounded ``(H / s, W / s)`` (848 / 3 rounds up).
    """
    s = config.grid_stride_px or 1
    zg, straddle = block_mean_depth(depth_m, valid, s, frame.intrinsics.fx_px, config)
    intrinsics = frame.intrinsics
    if s > 1:
        intrinsics = replace(
            intrinsics.scaled(1.0 / s), width_px=zg.shape[1], height_px=zg.shape[0]
        )
    return _Grid(zg, np.isfinite(zg), straddle, intrinsics)


def _set_full_resolution_floor_mask(floor: FloorPlane, valid: np.ndarray, s: int) -> None:
    """Replace the floor's grid inlier mask by its (H, W) bool full-resolution version.

    The grid's inlier blocks, where the pixel itself is valid (``valid`` (H, W) bool):
    the blocks' mean depth averages the noise the margin allows. ``inlier_ratio`` is
    then the full-resolution inliers over the valid pixels.
    """
    assert floor.inlier_mask is not None
    inlier = _upsample_nearest(floor.inlier_mask.view(np.uint8), s, valid.shape).view(bool)
    inlier &= valid
    floor.inlier_mask = inlier
    floor.inlier_ratio = float(np.count_nonzero(inlier)) / max(1, int(np.count_nonzero(valid)))


def _candidates(
    grid: _Grid, heights_m: np.ndarray, margin_m: np.ndarray, config: DepthConfig
) -> np.ndarray:
    """Grid cells above the floor margin and below ``max_object_height_m``; (h, w) bool.

    ``heights_m`` and ``margin_m`` are (h, w) float32 metres, as ``fit_floor_organized``
    gives them.
    """
    with np.errstate(invalid="ignore"):
        return grid.valid & (heights_m > margin_m) & (heights_m < config.max_object_height_m)


def _segmentation_box(
    candidate: np.ndarray, min_grid_points: int, config: DepthConfig
) -> Box2D | None:
    """Rows and columns of the grid box to segment, or None when no object can be in it.

    The box holds the candidate clusters (8-connected, ``candidate`` (h, w) bool) of at
    least ``min_grid_points`` cells: a smaller cluster has no region-growing seed and,
    apart from the others, cannot change their segmentation. Its margin covers what
    decides a pixel's edges (the stencils' reach) around every pixel that may join an
    object (within the join distance of a seed).
    """
    labels, areas = labelled_components(candidate.view(np.uint8), 8)
    big = areas >= min_grid_points
    big[0] = False  # the non-candidates
    if not big.any():
        return None
    # The box of the kept clusters from their cells (OpenCV's statistics cost more).
    kept = big.take(labels)
    rows, cols = np.flatnonzero(kept.any(axis=1)), np.flatnonzero(kept.any(axis=0))
    reach = config.smooth_window_px + 2 * config.crease_step_px + 2
    pad = reach + config.smooth_window_px + config.crease_step_px
    r0, r1 = max(0, int(rows[0]) - pad), min(candidate.shape[0], int(rows[-1]) + 1 + pad)
    c0, c1 = max(0, int(cols[0]) - pad), min(candidate.shape[1], int(cols[-1]) + 1 + pad)
    return slice(r0, r1), slice(c0, c1)


def _above_floor(
    frame: Frame, valid: np.ndarray, floor: FloorPlane, box: Box2D, config: DepthConfig
) -> np.ndarray:
    """Pixels of the full-resolution ``box`` (unit-step slices inside the image) that are
    valid (``valid`` (H, W) bool), above the floor margin and below
    ``max_object_height_m``; shape of the box, bool.

    Heights and noise margins are computed per pixel, in the box only (each pixel's
    result does not depend on the box).
    """
    assert frame.depth_m is not None
    z_box = frame.depth_m[box]
    shape = z_box.shape
    rdn = ray_dot_normal(
        frame.intrinsics, floor.normal_camera, box=box, out=scratch("rdn", shape, np.float32)
    )
    h_box = np.multiply(z_box, rdn, out=scratch("h_box", shape, np.float32))
    h_box += np.float32(floor.offset_camera_m)
    margin = floor_margin_m(z_box, rdn, config, out=scratch("margin", shape, np.float32))
    with np.errstate(invalid="ignore"):
        above: np.ndarray = h_box > margin
        above &= h_box < np.float32(config.max_object_height_m)
    above &= valid[box]
    return above


def _pixel_rays(
    intrinsics: CameraIntrinsics, shape: tuple[int, int]
) -> tuple[np.ndarray, np.ndarray]:
    """``(u - cx) / fx`` of every column (W,) and ``(v - cy) / fy`` of every row (H,) of
    an (H, W) image, float32, read-only (shared between frames of one camera): the
    camera point of pixel (u, v) at depth z is ``z * (rays_x[u], rays_y[v], 1)``."""
    k = intrinsics
    return _cached_rays(k.fx_px, k.fy_px, k.cx_px, k.cy_px, shape[0], shape[1])


@functools.lru_cache(maxsize=8)
def _cached_rays(
    fx_px: float, fy_px: float, cx_px: float, cy_px: float, height_px: int, width_px: int
) -> tuple[np.ndarray, np.ndarray]:
    cols = np.arange(width_px, dtype=np.float32)
    rows = np.arange(height_px, dtype=np.float32)
    rays_x = (cols - np.float32(cx_px)) / np.float32(fx_px)
    rays_y = (rows - np.float32(cy_px)) / np.float32(fy_px)
    rays_x.flags.writeable = False
    rays_y.flags.writeable = False
    return rays_x, rays_y


def _object_pixels(
    frame: Frame,
    valid: np.ndarray,
    floor: FloorPlane,
    crop: _LabelCrop,
    label: int,
    box_g: Box2D,
    config: DepthConfig,
) -> _ObjectPixels | None:
    """The pixels of region ``label`` (box ``box_g`` of ``crop.grid_labels``), or None
    when fewer than ``min_object_points``.

    The region's cells at full resolution (nearest upsampling), kept on the pixels that
    are themselves above the floor (``_above_floor``, in the region's box only: the
    regions cover a small part of the segmented box). The region's box comes from the
    grid labels (s^2 times fewer pixels) and is tightened at full resolution: the margin
    test may have removed its outer rows or columns.
    """
    assert frame.depth_m is not None
    image_shape = frame.depth_m.shape
    s = config.grid_stride_px or 1
    y0, x0 = crop.row0_px + box_g[0].start * s, crop.col0_px + box_g[1].start * s
    y1 = min(crop.row0_px + box_g[0].stop * s, image_shape[0])
    x1 = min(crop.col0_px + box_g[1].stop * s, image_shape[1])
    cells = crop.grid_labels[box_g] == label
    in_box = _upsample_nearest(cells.view(np.uint8), s, (y1 - y0, x1 - x0)).view(bool)
    in_box &= _above_floor(frame, valid, floor, (slice(y0, y1), slice(x0, x1)), config)
    flat = np.flatnonzero(in_box)  # raster order: the first and last give the rows
    n_points = len(flat)
    if n_points < config.min_object_points:
        return None
    wc = in_box.shape[1]
    r_first, r_last = int(flat[0]) // wc, int(flat[-1]) // wc
    cols_in = np.flatnonzero(in_box[r_first : r_last + 1].any(axis=0))
    box_px = (x0 + int(cols_in[0]), y0 + r_first, x0 + int(cols_in[-1]) + 1, y0 + r_last + 1)
    step = max(1, n_points // config.object_sample_points)
    rr, cc = np.divmod(flat[::step] if step > 1 else flat, wc)
    rr += y0
    cc += x0
    return _ObjectPixels(in_box, (y0, x0), image_shape, box_px, n_points, rr, cc)


def _height_percentiles(
    xs: np.ndarray, ys: np.ndarray, zs: np.ndarray, floor: FloorPlane
) -> tuple[float, float, float]:
    """Bottom, robust top and top height (m) above the floor of (N,) float32 camera points.

    The ``_PERCENTILES`` by nearest rank, from one partial sort of ``n . p + d``.
    """
    n_sample = len(zs)
    nf = floor.normal_camera.astype(np.float32)
    h = xs * nf[0] + ys * nf[1] + zs * nf[2]
    h += np.float32(floor.offset_camera_m)
    ranks = [min(n_sample - 1, int(n_sample * q / 100.0)) for q in _PERCENTILES]
    bottom, robust_top, top = (float(q) for q in np.partition(h, ranks)[ranks])
    return bottom, robust_top, top


def _footprint(
    xs: np.ndarray, ys: np.ndarray, zs: np.ndarray, e1: np.ndarray, e2: np.ndarray
) -> tuple[float, float, float]:
    """Length, width (m) and area (m^2) of (N,) float32 camera points seen on the floor.

    The points are projected on the floor's in-plane axes ``e1``, ``e2`` (3,); length and
    width are the sides of the minimum-area rectangle, area is the convex hull's.
    """
    u = xs * np.float32(e1[0]) + ys * np.float32(e1[1]) + zs * np.float32(e1[2])
    v = xs * np.float32(e2[0]) + ys * np.float32(e2[1]) + zs * np.float32(e2[2])
    # The hull sorts its points by x first; handed them sorted by numpy's argsort, it has
    # less to do (same hull: it depends only on the set of points).
    order = np.argsort(u)
    xy = np.empty((len(u), 2), dtype=np.float32)
    xy[:, 0] = u.take(order)
    xy[:, 1] = v.take(order)
    hull = cv2.convexHull(xy)  # the rectangle and the area need only the hull
    (_, _), (len1, len2), _ = cv2.minAreaRect(hull)
    return max(len1, len2), min(len1, len2), float(cv2.contourArea(hull))


def _measure(
    frame: Frame,
    floor: FloorPlane,
    rays: tuple[np.ndarray, np.ndarray],
    basis: tuple[np.ndarray, np.ndarray],
    pixels: _ObjectPixels,
    min_height_m: Callable[[float], float],
) -> tuple[_Measurements | None, float]:
    """Measure one object on the sample of its pixels.

    ``rays`` are ``_pixel_rays`` of the frame, ``basis`` the floor's two in-plane unit
    axes (3,). The sample is an even spread over the object: heights, centroid, footprint
    and colour come out within millimetres of using all pixels, at a fraction of the
    cost. ``min_height_m`` gives the smallest detectable height at a depth (m); it is
    returned with the measurements, which are None (and nothing more measured) when the
    object's upper quarter (75th height percentile) is below it.
    """
    assert frame.depth_m is not None
    rr, cc = pixels.sample_rows_px, pixels.sample_cols_px
    # Flat indices into the full image: every gather below is one take on a 1-D array.
    idx = rr * frame.depth_m.shape[1] + cc
    zs = frame.depth_m.ravel().take(idx)
    xs = zs * rays[0].take(cc)
    ys = zs * rays[1].take(rr)
    bottom, robust_top, top = _height_percentiles(xs, ys, zs, floor)
    min_h = min_height_m(float(zs.mean()))
    if robust_top < min_h:
        return None, min_h
    # float32 sums are pairwise (exact to ~1e-6 here) and cheaper than float64.
    centroid = np.array([float(c.sum()) for c in (xs, ys, zs)]) / len(zs)
    length, width, area = _footprint(xs, ys, zs, *basis)
    world = (
        transform_points(frame.T_world_camera, centroid)
        if frame.T_world_camera is not None
        else None
    )
    # OpenCV's mean of an (n, 1, 3) image: cheaper than numpy's axis-0 mean of (n, 3) uint8.
    mean_color = cv2.mean(frame.color.reshape(-1, 3).take(idx, axis=0).reshape(-1, 1, 3))
    return _Measurements(
        min_detectable_height_m=min_h,
        centroid_camera_m=centroid,
        centroid_world_m=world,
        extent_m=np.array([length, width, top - bottom]),
        top_height_m=top,
        robust_top_height_m=robust_top,
        bottom_height_m=bottom,
        footprint_area_m2=area,
        mean_color=np.round(mean_color[:3]).astype(np.uint8),
    ), min_h


def _bottom_occluded(
    depth_m: np.ndarray, pixels: _ObjectPixels, fx_px: float, config: DepthConfig
) -> bool:
    """Whether a nearer surface hides the object's bottom: below the lowest pixel of at
    least ``occluded_bottom_min_fraction`` of its columns, within
    ``occlusion_search_px`` rows, the depth is nearer by more than a depth jump (the
    segmentation's: the step of a surface at ``max_incidence_deg`` over one grid cell
    plus ``jump_k_sigma`` noise sigmas), so what holds it up is not in view.

    ``depth_m`` is the frame's (H, W) float32 depth (m, NaN invalid), ``fx_px`` its
    focal length (pixels).
    """
    m = pixels.box_mask
    cols = np.flatnonzero(m.any(axis=0))
    if len(cols) == 0:
        return False
    y0, x0 = pixels.box_origin_px
    lowest = y0 + m.shape[0] - 1 - np.argmax(m[::-1, cols], axis=0)
    cols_img = x0 + cols
    z_obj = depth_m[lowest, cols_img]
    nearest_below = np.full(len(cols), np.nan, dtype=np.float32)
    for k in range(1, config.occlusion_search_px + 1):
        rows = lowest + k
        inside = rows < depth_m.shape[0]
        z_below = np.full(len(cols), np.nan, dtype=np.float32)
        z_below[inside] = depth_m[rows[inside], cols_img[inside]]
        np.fmin(nearest_below, z_below, out=nearest_below)
    s = config.grid_stride_px or 1
    step = float(np.tan(np.radians(config.max_incidence_deg))) * s
    jump = z_obj * np.float32(step / fx_px) + np.float32(
        config.jump_k_sigma * np.sqrt(2.0)
    ) * config.sigma_z_m(z_obj)
    with np.errstate(invalid="ignore"):
        hidden = (z_obj - nearest_below) > jump
    return bool(np.mean(hidden) >= config.occluded_bottom_min_fraction)


def _depth_object(pixels: _ObjectPixels, m: _Measurements, bottom_occluded: bool) -> DepthObject:
    """The DepthObject of one region's pixels and measurements (``id`` set later)."""
    return DepthObject(
        mask=pixels.mask(),
        box_px=pixels.box_px,
        centroid_camera_m=m.centroid_camera_m,
        centroid_world_m=m.centroid_world_m,
        extent_m=m.extent_m,
        top_height_m=m.top_height_m,
        bottom_height_m=m.bottom_height_m,
        footprint_area_m2=m.footprint_area_m2,
        n_points=pixels.n_points,
        mean_color=m.mean_color,
        robust_top_height_m=m.robust_top_height_m,
        min_detectable_height_m=m.min_detectable_height_m,
        bottom_occluded=bottom_occluded,
    )


def _measure_objects(
    frame: Frame,
    valid: np.ndarray,
    floor: FloorPlane,
    crop: _LabelCrop,
    min_height_m: Callable[[float], float],
    config: DepthConfig,
    n_full: int,
) -> tuple[list[DepthObject], list[int]]:
    """The regions of ``crop`` that pass the object tests, in label order, ``id`` 0, and
    the labels of the regions too large to be objects.

    A region is an object when it has ``min_object_points`` pixels, its upper quarter
    reaches the minimum detectable height at its depth (``min_height_m``) and its largest
    extent is within ``[min_object_size_m, max_object_size_m]``. A region of a partial
    seed (label above ``n_full``) is an object only when a nearer surface hides its
    bottom: a thing partly in view; elsewhere a small seed is floor noise.
    """
    assert frame.depth_m is not None
    shape = frame.depth_m.shape
    rays = _pixel_rays(frame.intrinsics, shape)
    basis = floor_basis(floor.normal_camera)
    objects: list[DepthObject] = []
    oversized: list[int] = []
    # A region's pixels are a subset of its cells' s x s blocks: one with fewer than
    # min_object_points pixels in its blocks is no object, without a look at full resolution.
    s = config.grid_stride_px or 1
    cells = np.bincount(crop.grid_labels.ravel())
    for label, box_g in enumerate(ndimage.find_objects(crop.grid_labels), start=1):
        if box_g is None or int(cells[label]) * s * s < config.min_object_points:
            continue
        pixels = _object_pixels(frame, valid, floor, crop, label, box_g, config)
        if pixels is None:
            continue
        m, _ = _measure(frame, floor, rays, basis, pixels, min_height_m)
        if m is None:
            continue
        size = max(float(m.extent_m.max()), 0.0)
        if size > config.max_object_size_m:
            oversized.append(label)
        if size < config.min_object_size_m or size > config.max_object_size_m:
            continue
        occluded = _bottom_occluded(frame.depth_m, pixels, float(frame.intrinsics.fx_px), config)
        if label > n_full and not occluded:
            continue
        objects.append(_depth_object(pixels, m, occluded))
    return objects, oversized


def min_height_grid_m(depth_m: np.ndarray, floor: FloorPlane) -> np.ndarray:
    """The minimum detectable height (m) at each depth of ``depth_m`` (any shape, metres),
    as :meth:`FloorNoise.min_detectable_height_m` gives it for one depth; float32."""
    noise = floor.noise
    assert noise is not None
    z = np.asarray(depth_m, dtype=np.float32)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_n = np.minimum(np.float32(1.0), np.float32(floor.camera_height_m) / z)
        z2 = z * z
        h = (
            np.float32(noise.detect_k_sigma) * (noise.sigma0_m + noise.sigma2_per_m * z2)
            + np.float32(noise.disparity_step_per_m) * z2
        ) * cos_n
    out: np.ndarray = np.maximum(h, np.float32(noise.min_object_height_m))
    if noise.floor_bias_m:
        bias = np.asarray(noise.floor_bias_m, dtype=np.float32)
        with np.errstate(invalid="ignore"):
            # The bin of each depth, the last for beyond, 0 for NaN (fmax drops it).
            q = np.fmax(z / np.float32(noise.bias_bin_m), np.float32(0.0))
            idx = np.minimum(q, np.float32(len(bias) - 1)).astype(np.intp)
        out += bias[idx]
    return out


def _floor_noise(
    frame: Frame,
    grid: _Grid,
    heights_g: np.ndarray,
    floor: FloorPlane,
    config: DepthConfig,
    sensor: str,
    noise_state: NoiseEstimator | None,
) -> FloorNoise:
    """The noise of this frame's floor (smoothed by ``noise_state`` in a sequence), or the
    prior when ``measure_noise`` is off."""
    if not config.measure_noise:
        return prior_noise(config, sensor)
    assert frame.depth_m is not None
    cells = grid.valid & floor_band(heights_g, grid.depth_m, config)
    bins = measure_floor_noise(
        frame.depth_m,
        grid.depth_m,
        heights_g,
        cells,
        floor.normal_camera,
        floor.offset_camera_m,
        frame.intrinsics,
        config.grid_stride_px or 1,
        config,
    )
    if noise_state is not None:
        bins = noise_state.update(bins, float(frame.timestamp_s), config, sensor)
    return fit_noise(bins, config, sensor)


def _segment(
    frame: Frame,
    grid: _Grid,
    valid: np.ndarray,
    floor: FloorPlane,
    candidate: np.ndarray,
    config: DepthConfig,
) -> tuple[list[DepthObject], np.ndarray | None, Box2D | None, list[int]]:
    """Regions grown from ``candidate`` (grid, (h, w) bool) and the objects among them.

    Returns the objects, the grid labels and their box (None when nothing was grown)
    and the labels of the regions too large to be objects.
    """
    s = config.grid_stride_px or 1
    min_grid_points = max(1, config.min_object_points // (s * s))
    box_g = _segmentation_box(candidate, min_grid_points, config)
    if box_g is None:
        return [], None, None, []
    grid_labels, n_labels, n_full = grow_regions_with_partial(
        grid.depth_m[box_g],
        candidate[box_g],
        grid.intrinsics.fx_px,
        config,
        grid.straddle[box_g],
        min_grid_points,
        max(1, config.partial_seed_points // (s * s)),
    )
    if n_labels == 0:
        return [], None, None, []
    # No region is smaller than min_grid_points: each grew from a seed at least that big.
    crop = _LabelCrop(grid_labels, box_g[0].start * s, box_g[1].start * s)

    def min_height(z_m: float) -> float:
        return floor.min_detectable_height_m(z_m)

    objects, oversized = _measure_objects(frame, valid, floor, crop, min_height, config, n_full)
    return objects, grid_labels, box_g, oversized


def detect_obstacles(
    frame: Frame,
    config: DepthConfig | None = None,
    camera_height_prior_m: float | None = None,
    noise: NoiseEstimator | None = None,
) -> tuple[FloorPlane, list[DepthObject]]:
    """Fit the floor, measure its noise, remove it with a noise-aware margin, clean the
    artefacts beside large holes, and segment what stands on it.

    Parameters
    ----------
    frame : Frame
        ``depth_m`` (H, W) float32 metres, NaN invalid; ``color`` (H, W, 3) uint8 RGB;
        ``T_world_camera`` (4, 4) optional.
    config : DepthConfig, optional
        Its sensor preset (``sensor``) is applied for the frame's size.
    camera_height_prior_m : float, optional
        Without a pose: the camera's expected height above the floor (m); a support plane
        at another height is not the floor (``FloorPlane.support_not_floor``, no objects).
    noise : NoiseEstimator, optional
        Smooths the measured noise over the frames of a sequence (kept by the caller).

    Returns
    -------
    floor : FloorPlane
        ``found=False`` with a reason when no floor is in view; then no objects.
        ``inlier_mask`` is (H, W) bool; ``noise`` the measured noise.
    objects : list of DepthObject
        Sorted by distance from the camera, nearest first; ``id`` counts from 1.
    """
    config = config or DepthConfig()
    if frame.depth_m is None:
        return FloorPlane.none("the frame has no depth image"), []
    depth = frame.depth_m
    k = frame.intrinsics
    resolved = resolve_sensor(config, depth.shape[1], depth.shape[0], float(k.fx_px))
    config = resolved.config
    s = config.grid_stride_px or 1
    if min(depth.shape) < max(_MIN_GRID_SIDE_PX * s, _MIN_IMAGE_SIDE_PX):
        return FloorPlane.none(f"frame {depth.shape[1]}x{depth.shape[0]} is too small"), []
    valid = valid_depth(depth, config)
    grid = _segmentation_grid(frame, depth, valid, config)
    floor, heights_g, _ = fit_floor_organized(
        grid.depth_m,
        grid.valid,
        grid.intrinsics,
        config,
        frame.T_world_camera,
        frame.intrinsics.width_px,
        camera_height_prior_m,
    )
    floor.sensor_warning = resolved.warning
    if not floor.found or heights_g is None:
        return floor, []
    floor.noise = _floor_noise(frame, grid, heights_g, floor, config, resolved.sensor, noise)
    # From here on every threshold uses the measured noise (the prior when not measured).
    config = with_noise(config, floor.noise)
    _set_full_resolution_floor_mask(floor, valid, s)
    rdn_g = ray_dot_normal(grid.intrinsics, floor.normal_camera)
    margin_g = floor_margin_m(grid.depth_m, rdn_g, config)
    candidate = _candidates(grid, heights_g, margin_g, config)
    candidate &= ~speckles(grid.valid, config)
    candidate &= ~hole_ramp_cells(
        candidate,
        grid.valid,
        grid.depth_m,
        heights_g,
        grid.intrinsics,
        floor.normal_camera,
        floor.camera_height_m,
        config,
    )
    objects, grid_labels, box_g, oversized = _segment(frame, grid, valid, floor, candidate, config)
    # The detectable height of every grid cell, made once for the peel and the local floors.
    min_height_g: np.ndarray | None = None
    if oversized and config.peel_oversized and grid_labels is not None and box_g is not None:
        # Peel the floor-level layer of segments too large to be objects and grow again:
        # what stands in a patch of floor noise is not dropped with it.
        min_height_g = min_height_grid_m(grid.depth_m, floor)
        peel = np.zeros(candidate.shape, dtype=bool)
        big = np.isin(grid_labels, oversized)
        with np.errstate(invalid="ignore"):
            big &= heights_g[box_g] > min_height_g[box_g]
        peel[box_g] = big
        more, _, _, _ = _segment(frame, grid, valid, floor, peel, config)
        objects += more
    if objects:
        if min_height_g is None:
            min_height_g = min_height_grid_m(grid.depth_m, floor)
        floor_max_g = min_height_g * np.float32(config.local_floor_max_rise)
        floors = local_floors(
            objects, heights_g, floor_max_g, s, float(grid.intrinsics.fx_px), floor, config
        )
        objects = rise_above_local_floor(objects, floors, config.detect_k_sigma)
        floor_patch = continues_floor(
            objects,
            heights_g,
            grid.depth_m,
            floor_max_g,
            s,
            float(grid.intrinsics.fx_px),
            floor,
            config,
        )
        objects = [o for o, patch in zip(objects, floor_patch, strict=True) if not patch]
    objects.sort(key=lambda o: float(np.linalg.norm(o.centroid_camera_m)))
    for i, obj in enumerate(objects, start=1):
        obj.id = i
    return floor, objects
