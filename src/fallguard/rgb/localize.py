"""RGB path: place each 2D detector box in 3D from the depth inside it.

The box holds the object and whatever is behind or in front of it (floor, wall, a
chair leg). Three ways of segmenting the object's depth out of the box, after the
paper's "Object localization" section, all selectable in :class:`LocalizeConfig`:

- ``histogram``: k equal-width bins over the box's depth range; the fullest bin is the
  object; its distance is the median of the depths in that bin (more precise than the
  bin centre, and the same bin choice);
- ``kmeans``: k clusters of the 1-D depth values (deterministic Lloyd's iterations from
  quantile seeds); the mean of the largest cluster;
- ``double_threshold``: d_B = mean depth; drop depths > d_B + x_B (background);
  d_F = mean of the rest; drop depths < d_F - x_F (foreground clutter); the mean of
  what remains.

The object's camera-frame position is then X = (u - cx) Z / fx, Y = (v - cy) Z / fy at
the box centre (u, v), with Z the segmented distance, and its world position through
``T_world_camera``. When the box holds no valid depth (or the frame has none), the
ray through the box's bottom centre, where an object standing on the floor touches it,
is intersected with the floor plane: the depth path's plane if found, else the world
floor z = 0 through the known pose, else a plane from a configured camera height and
pitch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from fallguard.depth.types import FloorPlane
from fallguard.errors import InputError
from fallguard.frame import CameraIntrinsics
from fallguard.geometry import (
    backproject_pixels,
    head_camera_pose,
    invert_transform,
    pixel_on_plane,
    transform_plane,
    transform_points,
)
from fallguard.models.types import Detection2D

Method = Literal["histogram", "kmeans", "double_threshold"]
METHODS: tuple[Method, ...] = ("histogram", "kmeans", "double_threshold")


@dataclass
class LocalizeConfig:
    """Parameters of the RGB-path localization.

    Attributes
    ----------
    method : "histogram" | "kmeans" | "double_threshold"
        Default double thresholding: the smallest error in ``fallguard eval hazards``,
        median / 90th percentile against the visible surface, on 20 simulated clutter
        scenes at 1-3 m: 1.1 / 3.7 cm (histogram 1.5 / 7.2, k-means 1.5 / 6.2), and on
        the real mOSD frames (``--labeled``, segment boxes, 0.5-2 m): 1.1 / 3.2 cm
        (histogram 1.8 / 4.2, k-means 1.5 / 3.6).
    histogram_bins : int
        k of the histogram method.
    kmeans_k : int
        Number of depth clusters of the k-means method.
    kmeans_iterations : int
        Lloyd's iterations (1-D converges in a few).
    back_margin_m : float
        x_B of double thresholding: depths beyond d_B + x_B are background.
    front_margin_m : float
        x_F of double thresholding: depths nearer than d_F - x_F are foreground clutter.
    box_fraction : float
        Use the central fraction of the box (per side) for the depth values; 1.0 = whole box.
    max_samples : int
        Depth values beyond this many are subsampled on a regular grid (speed only).
    min_points : int
        Fewer valid depth values than this -> the floor-ray fallback.
    fallback_camera_height_m, fallback_camera_pitch_deg : float or None
        Floor plane for the fallback when neither the depth path's plane nor the pose is
        known. None: no such plane (the detection then has no position). The height
        alone is also the depth path's camera-height prior (a support plane at another
        height is not the floor; ``DepthConfig.prior_height_tolerance_m``).
    height_quantile : float
        Quantile of the segmented points' heights above the floor taken as the object's
        bottom (``q``) and top (``1 - q``), robust to a few stray pixels.
    support_rows_fraction, support_cols_fraction : float
        The box's bottom-centre region, where an object touches what it stands on: its
        last ``support_rows_fraction`` of rows and central ``support_cols_fraction`` of
        columns. The median height above the floor of the depth there is the detection's
        ``support_height_m`` (about 0 for a chair, whose depth segment may be its seat
        only; the table top for a cup).
    """

    method: Method = "double_threshold"
    histogram_bins: int = 10
    kmeans_k: int = 3
    kmeans_iterations: int = 10
    back_margin_m: float = 0.10
    front_margin_m: float = 0.10
    box_fraction: float = 1.0
    max_samples: int = 4000
    min_points: int = 10
    fallback_camera_height_m: float | None = None
    fallback_camera_pitch_deg: float | None = None
    height_quantile: float = 0.05
    support_rows_fraction: float = 0.1
    support_cols_fraction: float = 0.5

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise InputError(
                "localization.method", f"unknown method {self.method!r}; use one of {METHODS}"
            )
        if self.histogram_bins < 1 or self.kmeans_k < 1:
            raise InputError("localization", "histogram_bins and kmeans_k must be >= 1")
        height = self.fallback_camera_height_m
        if height is not None and not height > 0:  # NaN too
            raise InputError(
                "localization.fallback_camera_height_m",
                f"the camera's height above the floor must be positive, got {height!r} m",
            )
        if not 0.0 < self.box_fraction <= 1.0:
            raise InputError("localization.box_fraction", "must be in (0, 1]")


@dataclass
class LocalizedDetection:
    """A 2D detection placed in 3D.

    Attributes
    ----------
    detection : Detection2D
    position_camera_m : ndarray, shape (3,), float64, or None
        Object position in the camera frame (None: no depth and no floor plane).
    position_world_m : ndarray, shape (3,), or None
        The same in the world frame (None without a pose).
    method : str
        The depth method used, or ``"floor_ray"`` for the fallback, or ``"none"``.
    n_depth_points : int
        Valid depth values in the box (before segmentation).
    fallback : bool
        True when the position comes from the floor ray.
    distance_m : float
        Segmented distance Z along the optical axis (NaN when none).
    bottom_height_m, top_height_m : float
        Lowest and highest segmented point above the floor (NaN without floor or depth).
    size_m : ndarray, shape (3,), or None
        (length, width, height) in the convention of every object size: along the floor's
        two in-plane axes (length >= width) and its normal. From the image: the box
        width at distance Z (across the view) and the depth spread (along it) as the two
        floor sides, ``top_height_m - bottom_height_m`` as the height; NaN where unknown
        (the floor ray has no depth spread and no top). None without a position.
    box_width_m, box_height_m : float
        The box's sides in metres at distance Z, in the image plane (NaN without a
        position).
    depth_spread_m : float
        5th to 95th percentile of the segmented depths (NaN for the floor ray or none).
    n_segment_points : int
        Depth values the segmentation kept (0 for the floor ray or none).
    floor_source : str
        Where the floor ray's plane came from (see :func:`fallback_floor_camera`); empty
        when no floor ray was cast.
    support_height_m : float
        Median height above the floor of the depth in the box's bottom-centre region (see
        ``LocalizeConfig.support_rows_fraction``); NaN without depth there or a floor.
    """

    detection: Detection2D
    position_camera_m: np.ndarray | None
    position_world_m: np.ndarray | None
    method: str
    n_depth_points: int
    fallback: bool
    distance_m: float = float("nan")
    bottom_height_m: float = float("nan")
    top_height_m: float = float("nan")
    size_m: np.ndarray | None = None
    box_width_m: float = float("nan")
    box_height_m: float = float("nan")
    depth_spread_m: float = float("nan")
    n_segment_points: int = 0
    floor_source: str = ""
    support_height_m: float = float("nan")


def floor_size_m(side_a_m: float, side_b_m: float, height_m: float) -> np.ndarray:
    """(length, width, height), shape (3,), float64, from two floor sides in any order:
    length the larger known side, width the other (NaN when unknown)."""
    sides = sorted((v for v in (side_a_m, side_b_m) if np.isfinite(v)), reverse=True)
    sides += [float("nan")] * (2 - len(sides))
    return np.array([sides[0], sides[1], height_m], dtype=np.float64)


# --- the three depth segmentations (1-D, pure) ------------------------------------------


def histogram_depth(values_m: np.ndarray, bins: int) -> tuple[float, np.ndarray]:
    """Distance of the fullest of ``bins`` equal-width depth bins.

    Parameters
    ----------
    values_m : ndarray, shape (N,), float, all finite, N >= 1
    bins : int

    Returns
    -------
    distance_m : float
        Median of the values in the fullest bin (ties: the nearest bin).
    selected : ndarray, shape (N,), bool
        Values in that bin.
    """
    v = np.asarray(values_m, dtype=np.float64)
    lo, hi = float(v.min()), float(v.max())
    if hi - lo <= 0.0:
        return lo, np.ones(v.shape, dtype=bool)
    idx = np.minimum(((v - lo) / (hi - lo) * bins).astype(np.int64), bins - 1)
    counts = np.bincount(idx, minlength=bins)
    best = int(np.argmax(counts))  # argmax takes the first maximum: the nearest bin
    selected = idx == best
    return float(np.median(v[selected])), selected


def kmeans_depth(values_m: np.ndarray, k: int, iterations: int) -> tuple[float, np.ndarray]:
    """Mean of the largest of ``k`` 1-D k-means clusters of the depth values.

    Deterministic: centres start evenly spaced over the depth range (the histogram's
    bin centres, so separate surfaces seed separate clusters); Lloyd's iterations
    stop early when assignments no longer change. Ties: the nearer cluster.

    Returns (distance_m, selected) as :func:`histogram_depth`.
    """
    v = np.asarray(values_m, dtype=np.float64)
    k = max(1, min(k, int(np.unique(v).size)))
    lo, hi = float(v.min()), float(v.max())
    centres = lo + (np.arange(k) + 0.5) / k * (hi - lo)
    labels = np.zeros(v.shape, dtype=np.int64)
    for it in range(max(1, iterations)):
        new = np.argmin(np.abs(v[:, None] - centres[None, :]), axis=1)
        if it > 0 and np.array_equal(new, labels):
            break
        labels = new
        for j in range(k):
            members = v[labels == j]
            if members.size:
                centres[j] = members.mean()
    counts = np.bincount(labels, minlength=k)
    order = np.lexsort((centres, -counts))  # largest first, then nearest
    best = int(order[0])
    selected = labels == best
    return float(v[selected].mean()), selected


def double_threshold_depth(
    values_m: np.ndarray, back_margin_m: float, front_margin_m: float
) -> tuple[float, np.ndarray]:
    """Double thresholding of the paper.

    d_B = mean; keep v <= d_B + x_B; d_F = mean of those; keep v >= d_F - x_F; mean.
    A step that would empty the set is skipped (keeps the previous set).

    Returns (distance_m, selected) as :func:`histogram_depth`.
    """
    v = np.asarray(values_m, dtype=np.float64)
    d_b = v.mean()
    keep = v <= d_b + back_margin_m
    if not keep.any():
        keep = np.ones(v.shape, dtype=bool)
    d_f = v[keep].mean()
    keep2 = keep & (v >= d_f - front_margin_m)
    if keep2.any():
        keep = keep2
    return float(v[keep].mean()), keep


def segment_depth(values_m: np.ndarray, config: LocalizeConfig) -> tuple[float, np.ndarray]:
    """Dispatch to the configured method; returns (distance_m, selected mask)."""
    if config.method == "histogram":
        return histogram_depth(values_m, config.histogram_bins)
    if config.method == "kmeans":
        return kmeans_depth(values_m, config.kmeans_k, config.kmeans_iterations)
    return double_threshold_depth(values_m, config.back_margin_m, config.front_margin_m)


# --- floor planes for the fallback ------------------------------------------------------


def fallback_floor_camera(
    floor: FloorPlane | None, T_world_camera: np.ndarray | None, config: LocalizeConfig
) -> tuple[np.ndarray, float, str] | None:
    """The floor plane (camera frame) for the ray fallback, and where it came from.

    Order: the depth path's plane; the world floor z = 0 through the pose; a plane from
    the configured camera height and pitch. None when none is known.
    """
    if floor is not None and floor.found:
        return (
            np.asarray(floor.normal_camera, dtype=np.float64),
            float(floor.offset_camera_m),
            ("depth floor plane"),
        )
    if T_world_camera is not None:
        n, d = transform_plane(invert_transform(T_world_camera), np.array([0.0, 0.0, 1.0]), 0.0)
        return n, d, "world floor z=0 through the pose"
    if config.fallback_camera_height_m is not None and config.fallback_camera_pitch_deg is not None:
        T = head_camera_pose(config.fallback_camera_height_m, config.fallback_camera_pitch_deg)
        n, d = transform_plane(invert_transform(T), np.array([0.0, 0.0, 1.0]), 0.0)
        return n, d, "configured camera height and pitch"
    return None


def _box_window(
    box_px: tuple[float, float, float, float], shape: tuple[int, int], fraction: float
) -> tuple[int, int, int, int]:
    """Integer pixel window (x0, y0, x1, y1), exclusive end, clamped to the image."""
    h, w = shape
    x0, y0, x1, y1 = box_px
    cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
    hw, hh = 0.5 * (x1 - x0) * fraction, 0.5 * (y1 - y0) * fraction
    ix0 = int(np.clip(np.floor(cx - hw + 0.5), 0, w))
    iy0 = int(np.clip(np.floor(cy - hh + 0.5), 0, h))
    ix1 = int(np.clip(np.ceil(cx + hw - 0.5), 0, w))
    iy1 = int(np.clip(np.ceil(cy + hh - 0.5), 0, h))
    return ix0, iy0, max(ix0, ix1), max(iy0, iy1)


def support_height(
    box_px: tuple[float, float, float, float],
    depth_m: np.ndarray,
    intrinsics: CameraIntrinsics,
    floor: FloorPlane,
    config: LocalizeConfig,
) -> float:
    """Median height above the floor (m) of the depth in the box's bottom-centre region.

    ``depth_m`` (H, W) float metres, NaN invalid. NaN when the region holds fewer than
    ``config.min_points`` valid depths.
    """
    x0, y0, x1, y1 = box_px
    h, w = depth_m.shape
    cx, half = 0.5 * (x0 + x1), 0.5 * config.support_cols_fraction * (x1 - x0)
    rx0 = int(np.clip(np.floor(cx - half), 0, w))
    rx1 = int(np.clip(np.ceil(cx + half), rx0, w))
    ry1 = int(np.clip(np.ceil(y1), 0, h))
    ry0 = int(np.clip(np.floor(y1 - config.support_rows_fraction * (y1 - y0)), 0, ry1))
    region = depth_m[ry0:ry1, rx0:rx1]
    ys, xs = np.nonzero(np.isfinite(region))
    if ys.size < config.min_points:
        return float("nan")
    pts = backproject_pixels(xs + rx0, ys + ry0, region[ys, xs].astype(np.float64), intrinsics)
    return float(np.median(floor.height_above_m(pts)))


@dataclass
class _BoxDepth:
    """The valid depths in a detector box: ``values_m`` (N,) float64 at pixel columns
    ``xs`` and rows ``ys`` (N,) int64 (subsampled to ``LocalizeConfig.max_samples``);
    ``n_valid`` counts the box's valid depths before subsampling."""

    n_valid: int
    values_m: np.ndarray
    xs: np.ndarray
    ys: np.ndarray


def _box_depth(
    box_px: tuple[float, float, float, float], depth_m: np.ndarray | None, config: LocalizeConfig
) -> _BoxDepth:
    """The depths inside the box's central ``box_fraction`` (none without a depth image)."""
    empty = np.empty(0, dtype=np.int64)
    if depth_m is None:
        return _BoxDepth(0, np.empty(0), empty, empty)
    wx0, wy0, wx1, wy1 = _box_window(box_px, depth_m.shape, config.box_fraction)
    window = depth_m[wy0:wy1, wx0:wx1]
    n_px = window.size
    n_valid = int(np.count_nonzero(np.isfinite(window)))
    step = 1
    if n_px > config.max_samples:
        step = int(np.ceil(np.sqrt(n_px / config.max_samples)))
        window = window[::step, ::step]
    valid = np.isfinite(window)
    ys, xs = np.nonzero(valid)
    return _BoxDepth(n_valid, window[valid].astype(np.float64), xs * step + wx0, ys * step + wy0)


def _box_sides_m(
    box_px: tuple[float, float, float, float], distance_m: float, intrinsics: CameraIntrinsics
) -> tuple[float, float]:
    """Width and height (m) of a pixel box at ``distance_m`` along the optical axis."""
    x0, y0, x1, y1 = box_px
    return (x1 - x0) * distance_m / intrinsics.fx_px, (y1 - y0) * distance_m / intrinsics.fy_px


def _world(T_world_camera: np.ndarray | None, p_cam: np.ndarray) -> np.ndarray | None:
    return transform_points(T_world_camera, p_cam) if T_world_camera is not None else None


def _localize_in_depth(
    detection: Detection2D,
    box: _BoxDepth,
    depth_m: np.ndarray,
    intrinsics: CameraIntrinsics,
    config: LocalizeConfig,
    floor: FloorPlane | None,
    T_world_camera: np.ndarray | None,
) -> LocalizedDetection:
    """The position from the depth segmented out of the box (``config.method``)."""
    x0, y0, x1, y1 = detection.box_px
    z, selected = segment_depth(box.values_m, config)
    p_cam = backproject_pixels(0.5 * (x0 + x1), 0.5 * (y0 + y1), z, intrinsics)
    bottom = top = support = float("nan")
    if floor is not None and floor.found:
        pts = backproject_pixels(
            box.xs[selected], box.ys[selected], box.values_m[selected], intrinsics
        )
        h = floor.height_above_m(pts)
        q = config.height_quantile
        bottom, top = (float(v) for v in np.quantile(h, [q, 1.0 - q]))
        support = support_height(detection.box_px, depth_m, intrinsics, floor, config)
    sel = box.values_m[selected]
    lo, hi = np.quantile(sel, [0.05, 0.95])
    spread = float(hi - lo)
    width, height = _box_sides_m(detection.box_px, z, intrinsics)
    return LocalizedDetection(
        detection=detection,
        position_camera_m=p_cam,
        position_world_m=_world(T_world_camera, p_cam),
        method=config.method,
        n_depth_points=box.n_valid,
        fallback=False,
        distance_m=float(z),
        bottom_height_m=bottom,
        top_height_m=top,
        size_m=floor_size_m(width, spread, top - bottom),
        box_width_m=width,
        box_height_m=height,
        depth_spread_m=spread,
        n_segment_points=int(selected.sum()),
        support_height_m=support,
    )


def _localize_on_floor_ray(
    detection: Detection2D,
    n_valid: int,
    intrinsics: CameraIntrinsics,
    config: LocalizeConfig,
    floor: FloorPlane | None,
    T_world_camera: np.ndarray | None,
) -> LocalizedDetection:
    """The fallback: where the ray through the box's bottom centre meets the floor."""
    plane = fallback_floor_camera(floor, T_world_camera, config)
    if plane is None:
        return LocalizedDetection(detection, None, None, "none", n_valid, True)
    normal, offset, plane_source = plane
    u_b, v_b = detection.bottom_center_px
    # The bottom edge of a box is one past the last object row: sample the last row.
    hit = pixel_on_plane(u_b, v_b - 0.5, intrinsics, normal, offset)
    if hit is None:
        return LocalizedDetection(
            detection, None, None, "none", n_valid, True, floor_source=plane_source
        )
    z = float(hit[2])
    width, height = _box_sides_m(detection.box_px, z, intrinsics)
    return LocalizedDetection(
        detection=detection,
        position_camera_m=hit,
        position_world_m=_world(T_world_camera, hit),
        method="floor_ray",
        n_depth_points=n_valid,
        fallback=True,
        distance_m=z,
        bottom_height_m=0.0,
        top_height_m=float("nan"),
        size_m=floor_size_m(width, float("nan"), float("nan")),
        box_width_m=width,
        box_height_m=height,
        floor_source=plane_source,
    )


def localize_detection(
    detection: Detection2D,
    depth_m: np.ndarray | None,
    intrinsics: CameraIntrinsics,
    config: LocalizeConfig,
    floor: FloorPlane | None = None,
    T_world_camera: np.ndarray | None = None,
) -> LocalizedDetection:
    """Place one detector box in 3D: by the depth inside it, else by the floor ray.

    Parameters
    ----------
    detection : Detection2D
        Box in pixels of the color image.
    depth_m : ndarray, shape (H, W), float32 metres, NaN invalid; or None
    intrinsics : CameraIntrinsics
    config : LocalizeConfig
    floor : FloorPlane or None
        The depth path's floor (for heights and the fallback).
    T_world_camera : ndarray, shape (4, 4), or None

    Returns
    -------
    LocalizedDetection
    """
    box = _box_depth(detection.box_px, depth_m, config)
    if box.n_valid >= config.min_points and box.values_m.size:
        assert depth_m is not None
        return _localize_in_depth(
            detection, box, depth_m, intrinsics, config, floor, T_world_camera
        )
    return _localize_on_floor_ray(detection, box.n_valid, intrinsics, config, floor, T_world_camera)


def localize_detections(
    detections: list[Detection2D],
    depth_m: np.ndarray | None,
    intrinsics: CameraIntrinsics,
    config: LocalizeConfig,
    floor: FloorPlane | None = None,
    T_world_camera: np.ndarray | None = None,
) -> list[LocalizedDetection]:
    """:func:`localize_detection` for every detection, in order."""
    return [
        localize_detection(d, depth_m, intrinsics, config, floor, T_world_camera)
        for d in detections
    ]
