"""Find people in a frame whatever their pose, place their keypoints in 3D, tell their posture.

The 2D detector rarely boxes a person lying on the floor (a body seen sideways from above),
so the pose model also runs on the depth objects that have a lying body's size and shape.
Each candidate is cut out rotated so that its long axis is vertical (a body upright in the
crop, as the pose model expects), in the rotations its shape allows (an elongated one's
two, head one way or the other, side by side in one pose run); the rotation whose
keypoints score highest is kept. A candidate is a person when that score is high enough.

Keypoints are then placed in 3D from the depth image, or, without depth, on the floor ray:
in the vertical plane, facing the camera, through the floor point under the lowest
keypoint (less certain: it cannot tell a body lying along the view from one standing). The
posture follows from the heights above the floor of the head, shoulders and hips.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from fallguard.depth.types import DepthObject, FloorPlane
from fallguard.frame import Frame
from fallguard.geometry import backproject_pixels, floor_basis, pixel_on_plane, pixel_ray
from fallguard.models.pose import KEYPOINT_NAMES, N_KEYPOINTS, PAD_GREY, Pose2D, PoseEstimator
from fallguard.models.types import Detection2D
from fallguard.person._stats import covariance_2, mean_rows, medians, percentiles
from fallguard.person.config import PersonConfig

HEAD = tuple(
    KEYPOINT_NAMES.index(n) for n in ("nose", "left_eye", "right_eye", "left_ear", "right_ear")
)
SHOULDERS = (KEYPOINT_NAMES.index("left_shoulder"), KEYPOINT_NAMES.index("right_shoulder"))
HIPS = (KEYPOINT_NAMES.index("left_hip"), KEYPOINT_NAMES.index("right_hip"))
TORSO = HEAD + SHOULDERS + HIPS

#: Postures, from the heights of head, shoulders and hips above the floor.
LYING = "lying"
SITTING_ON_FLOOR = "sitting on the floor"
STANDING = "standing"  # upright, hips off the floor: standing, or sitting on a chair
UNKNOWN = "unknown"  # too few torso keypoints, or no floor to measure heights from

# A candidate this much longer than wide has one long axis to turn upright (two ways);
# otherwise all four quarter turns are tried.
_ELONGATED_RATIO = 1.3
# Every n-th mask pixel in each direction is enough for its principal axis.
_MASK_STRIDE_PX = 4
# Mask extent along an axis: between these percentiles of the pixels (robust to specks).
_EXTENT_PERCENTILES = (1.0, 99.0)
# Fewer valid depth points than this in a mask: no top-down view, the image crop instead.
_MIN_FLOOR_VIEW_POINTS = 20
# The top-down crop is at least this many pixels along the body.
_MIN_CROP_PX = 96
# Sizes are floored at this before taking logs (a degenerate footprint).
_TINY_M = 1e-3
# Footprint gaps are measured on one point per floor cell this wide: a fraction of the
# smallest gap that matters (PersonConfig.merge_gap_m), many fewer points than the mask's.
_FOOTPRINT_CELL_M = 0.02
# A ray to a candidate within about this many radians of its long axis does not fix the
# crop's across direction.
_PARALLEL_EPS = 1e-3
# A pair of rotations (`_pair_pose`) is resampled at most this many times the pose model's
# input size: area-shrunk from there, as finely as from the full crop.
_PAIR_OVERSAMPLING = 2.0
# The top of a candidate's visible surface: this percentile of its points' heights.
_TOP_PERCENTILE = 90.0


@dataclass(frozen=True)
class PersonCandidate:
    """An image region the pose model is run on.

    Attributes
    ----------
    box_px : (x0, y0, x1, y1)
        Region in pixels.
    source : str
        ``"rgb"`` for a detector's person box, ``"depth"`` for a depth object.
    index : int
        Position of the detection or (largest) depth object in the caller's list.
    mask : (H, W) bool or None
        The depth object's pixels; its principal axis gives the rotations to try.
    members : tuple of int
        Every depth object in the candidate: the depth segmentation may cut a body into
        pieces (torso, arms, legs), which `depth_candidates` joins again.
    body_deviation : float
        How far the candidate's footprint on the floor is from a typical lying adult's
        (``PersonConfig.body_length_m`` x ``body_width_m``): the sum of the absolute logs
        of the ratios of length and width, 0 for a person box. `find_people` tries the
        candidates with the smallest first, within its budget of pose runs.
    length_m : float
        A depth candidate's footprint length on the floor (m; 0 for a person box): its
        size for `fallguard.naming.cleared`.
    """

    box_px: tuple[float, float, float, float]
    source: str
    index: int
    mask: np.ndarray | None = None
    members: tuple[int, ...] = ()
    body_deviation: float = 0.0
    length_m: float = 0.0


@dataclass(frozen=True)
class PersonFinding:
    """A person found by the pose model, with keypoints in the image and in 3D.

    Attributes
    ----------
    candidate : PersonCandidate
    score : float
        Mean keypoint confidence in the kept rotation, in [0, 1].
    rotation_deg : float
        Angle of the kept crop's axes in the frame, degrees, clockwise on the screen: 0 for
        a body head up, -90 head to the image's left, 90 head to the right, 180 head down.
    keypoints_px : (17, 2) float64
        (x, y) in the frame's pixels, in `fallguard.models.pose.KEYPOINT_NAMES` order.
    keypoint_scores : (17,) float64
    keypoints_camera_m : (17, 3) float64
        Camera-frame positions; NaN where not placed (low score, no depth nor floor).
    heights_above_floor_m : (17,) float64
        Heights of those positions above the floor plane; NaN where unknown.
    placed_from : str
        ``"depth"`` (keypoints on the depth image), ``"floor ray"`` (no usable depth:
        in the vertical plane over the lowest keypoint's floor point) or ``"none"``.
    certain : bool
        False when placed from the floor ray or not placed at all.
    posture : str
        `LYING`, `SITTING_ON_FLOOR`, `STANDING` or `UNKNOWN`.
    reason : str
        The heights and thresholds the posture was decided by.
    """

    candidate: PersonCandidate
    score: float
    rotation_deg: float
    keypoints_px: np.ndarray
    keypoint_scores: np.ndarray
    keypoints_camera_m: np.ndarray
    heights_above_floor_m: np.ndarray
    placed_from: str
    certain: bool
    posture: str
    reason: str

    @property
    def on_floor(self) -> bool:
        """Lying or sitting on the floor: a person who may have fallen."""
        return self.posture in (LYING, SITTING_ON_FLOOR)


def person_box_candidates(
    detections: Sequence[Detection2D], config: PersonConfig | None = None
) -> list[PersonCandidate]:
    """The detector's person boxes with at least ``config.min_box_score``."""
    cfg = config or PersonConfig()
    return [
        PersonCandidate(_float_box(d.box_px), "rgb", i, members=(i,))
        for i, d in enumerate(detections)
        if d.class_name == "person" and d.score >= cfg.min_box_score
    ]


def _float_box(box_px: Sequence[float]) -> tuple[float, float, float, float]:
    """An (x0, y0, x1, y1) box of any numbers as floats."""
    x0, y0, x1, y1 = box_px
    return float(x0), float(y0), float(x1), float(y1)


def _size_verdict(length: float, width: float, top: float, cfg: PersonConfig) -> tuple[bool, str]:
    """Whether a footprint of ``length`` x ``width`` (m, along the floor) with its top
    ``top`` m above the floor looks like a body lying on the floor, and why."""
    if not cfg.min_length_m <= length <= cfg.max_length_m:
        return False, f"length {length:.2f} m outside [{cfg.min_length_m}, {cfg.max_length_m}]"
    if not cfg.min_width_m <= width <= cfg.max_width_m:
        return False, f"width {width:.2f} m outside [{cfg.min_width_m}, {cfg.max_width_m}]"
    if length > cfg.max_elongation * width:
        return False, f"{length / width:.1f} times longer than wide > {cfg.max_elongation}"
    if not cfg.min_top_height_m <= top <= cfg.max_top_height_m:
        return False, (
            f"top {top:.2f} m above the floor outside "
            f"[{cfg.min_top_height_m}, {cfg.max_top_height_m}]"
        )
    return True, f"{length:.2f} x {width:.2f} m, top {top:.2f} m: a body's size"


def _body_deviation(length: float, width: float, cfg: PersonConfig) -> float:
    """`PersonCandidate.body_deviation` of a footprint of ``length`` x ``width`` m."""
    return abs(math.log(max(length, _TINY_M) / cfg.body_length_m)) + abs(
        math.log(max(width, _TINY_M) / cfg.body_width_m)
    )


def _length_width(obj: DepthObject) -> tuple[float, float]:
    length, width = sorted((float(obj.extent_m[0]), float(obj.extent_m[1])), reverse=True)
    return length, width


def is_person_sized(obj: DepthObject, config: PersonConfig | None = None) -> tuple[bool, str]:
    """Whether a depth object could be a person on the floor (long, low, large), and why."""
    cfg = config or PersonConfig()
    return _size_verdict(*_length_width(obj), float(obj.top_height_m), cfg)


@dataclass(frozen=True)
class _Footprint:
    """A low depth object on the floor: its subsampled mask pixels' floor coordinates
    (M, 2) m and heights above the floor (M,) m (`_floor_points`: for its size and shape),
    and of these one per `_FOOTPRINT_CELL_M` cell (for gaps): pixels (N, 2) (x, y), floor
    coordinates (N, 2) m and their bounds (2,).
    """

    all_floor_m: np.ndarray
    heights_m: np.ndarray
    pixels: np.ndarray
    floor_m: np.ndarray
    lo_m: np.ndarray
    hi_m: np.ndarray


def _footprint(pixels: np.ndarray, floor_m: np.ndarray, heights_m: np.ndarray) -> _Footprint:
    """The footprint of points (M, 2) pixels and floor coordinates, (M,) heights."""
    cells = np.floor(floor_m / _FOOTPRINT_CELL_M).astype(np.int64)
    # Per column (1-D reductions: a reduction over the rows of an (M, 2) array is slow).
    u, v = cells[:, 0], cells[:, 1]
    v0 = v.min()
    keys = (u - u.min()) * (int(v.max() - v0) + 1) + (v - v0)
    _, first = np.unique(keys, return_index=True)
    cell_m = floor_m[first]
    x, y = cell_m[:, 0], cell_m[:, 1]
    lo, hi = np.array([x.min(), y.min()]), np.array([x.max(), y.max()])
    return _Footprint(floor_m, heights_m, pixels[first], cell_m, lo, hi)


def _stands_up(feet: Sequence[_Footprint], cfg: PersonConfig) -> bool:
    """Whether the points of ``feet`` (one thing) rise like a face standing up rather than
    lie like a body (``PersonConfig.max_top_share``)."""
    floor_m = np.concatenate([f.all_floor_m for f in feet])
    heights = np.concatenate([f.heights_m for f in feet])
    width = _principal(floor_m)[4]
    height, top = percentiles(heights, [50.0, _TOP_PERCENTILE])
    return bool(top - height > cfg.max_top_share * width)


def _footprint_gap(a: _Footprint, b: _Footprint, reach_m: float) -> tuple[float, int, int]:
    """(distance m, index in a, index in b) of the nearest points of two footprints on the
    floor; distance inf when farther apart than ``reach_m``."""
    from scipy.spatial import cKDTree

    (ax0, ay0), (ax1, ay1) = a.lo_m.tolist(), a.hi_m.tolist()
    (bx0, by0), (bx1, by1) = b.lo_m.tolist(), b.hi_m.tolist()
    if ax0 - reach_m > bx1 or ay0 - reach_m > by1 or bx0 - reach_m > ax1 or by0 - reach_m > ay1:
        return math.inf, -1, -1
    # Only the points near the other footprint's bounds can be nearest to it.
    na = _within(a.floor_m, bx0 - reach_m, by0 - reach_m, bx1 + reach_m, by1 + reach_m)
    nb = _within(b.floor_m, ax0 - reach_m, ay0 - reach_m, ax1 + reach_m, ay1 + reach_m)
    if not len(na) or not len(nb):
        return math.inf, -1, -1
    d, ka = cKDTree(a.floor_m[na]).query(b.floor_m[nb], k=1, distance_upper_bound=reach_m)
    k = int(np.argmin(d))
    if not np.isfinite(d[k]):
        return math.inf, -1, -1
    return float(d[k]), int(na[ka[k]]), int(nb[k])


def _within(xy: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Indices of the points ``xy`` (N, 2) in the box [x0, x1] x [y0, y1] (bounds included)."""
    x, y = xy[:, 0], xy[:, 1]
    return np.flatnonzero((x >= x0) & (x <= x1) & (y >= y0) & (y <= y1))


def _no_depth_between(
    p: np.ndarray, q: np.ndarray, depth_m: np.ndarray, masks: Sequence[np.ndarray]
) -> float:
    """Share of the pixels on the image segment from ``p`` to ``q`` ((x, y) pixels), outside
    ``masks``, that have no valid depth; 0 when all are inside them."""
    n = int(max(abs(q[0] - p[0]), abs(q[1] - p[1]))) + 1
    t = np.linspace(0.0, 1.0, n)
    xs = np.rint(p[0] + t * (q[0] - p[0])).astype(int)
    ys = np.rint(p[1] + t * (q[1] - p[1])).astype(int)
    outside = ~np.logical_or.reduce([m[ys, xs] for m in masks])
    if not outside.any():
        return 0.0
    z = depth_m[ys[outside], xs[outside]]
    return float(np.mean(~(np.isfinite(z) & (z > 0))))


def _bridged(
    i: int, j: int, ka: int, kb: int, feet: dict[int, _Footprint],
    objects: Sequence[DepthObject], depth_m: np.ndarray, cfg: PersonConfig,
) -> bool:  # fmt: skip
    """Whether the image between the nearest footprint points ``ka`` of object ``i`` and
    ``kb`` of ``j`` has mostly no depth (``PersonConfig.min_no_depth_share``)."""
    p, q = feet[i].pixels[ka], feet[j].pixels[kb]
    share = _no_depth_between(p, q, depth_m, (objects[i].mask, objects[j].mask))
    return share >= cfg.min_no_depth_share


def _groups(
    feet: dict[int, _Footprint], objects: Sequence[DepthObject], depth_m: np.ndarray,
    cfg: PersonConfig,
) -> list[tuple[list[int], float, float]]:  # fmt: skip
    """Groups of the objects with footprints ``feet`` that nearly touch on the floor, or
    whose gap the sensor saw no depth in (dark clothes may return none): pieces of one
    thing. Nearest pairs are joined first, and only while the joined footprint stays
    within a body's size (``max_length_m`` x ``max_width_m``).

    Returns (members, length_m, width_m) of each group of two or more objects.
    """
    idx = sorted(feet)
    reach = max(cfg.merge_gap_m, cfg.max_no_depth_gap_m)
    pairs = []
    for k, i in enumerate(idx):
        for j in idx[k + 1 :]:
            gap, ka, kb = _footprint_gap(feet[i], feet[j], reach)
            if gap <= reach:
                pairs.append((gap, i, j, ka, kb))
    parent = {i: i for i in idx}
    points = {i: f.all_floor_m for i, f in feet.items()}
    size: dict[int, tuple[float, float]] = {}

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for gap, i, j, ka, kb in sorted(pairs):
        ri, rj = root(i), root(j)
        if ri == rj:
            continue
        if gap > cfg.merge_gap_m and not _bridged(i, j, ka, kb, feet, objects, depth_m, cfg):
            continue
        joined = np.concatenate([points[ri], points[rj]])
        length, width = _principal(joined)[3:]
        if length <= cfg.max_length_m and width <= cfg.max_width_m:
            parent[ri] = rj
            points[rj] = joined
            size[rj] = (length, width)
    groups: dict[int, list[int]] = {}
    for i in idx:
        groups.setdefault(root(i), []).append(i)
    return [(g, *size[r]) for r, g in groups.items() if len(g) >= 2]


def depth_candidates(
    objects: Sequence[DepthObject],
    frame: Frame | None = None,
    floor: FloorPlane | None = None,
    config: PersonConfig | None = None,
    only: Sequence[int] | None = None,
) -> list[PersonCandidate]:
    """The depth objects that could be a person lying on the floor (`is_person_sized`).

    ``only``: the indices of the objects that may be (part of) a person (None: all); the
    others are neither tried nor joined to a group, nor is their footprint measured.

    Objects cut by the image's top edge are left out only with
    ``config.require_top_in_view`` (their measured top is only where the view ends, but a
    body lying far ahead runs off the view too: see `PersonConfig`).

    With the frame and its floor, low objects whose footprints on the floor nearly touch
    are also joined and tried as one (a body the depth segmentation cut into torso, arms
    and legs), up to a body's size (see ``PersonConfig.merge_gap_m``); the group must look
    like a body too. A person-sized object is also tried alone when it is in such a group
    (the group may hold things beside the body that spoil the pose); `find_people` keeps
    one person of candidates that share objects. With the floor, candidates whose points
    rise like a face standing up (``PersonConfig.max_top_share``) are left out.
    """
    cfg = config or PersonConfig()
    out = []
    seen = [
        i
        for i in (range(len(objects)) if only is None else only)
        if not (cfg.require_top_in_view and objects[i].box_px[1] <= 0)
    ]
    feet: dict[int, _Footprint] = {}
    if frame is not None and frame.depth_m is not None and floor is not None and floor.found:
        for i in (i for i in seen if objects[i].top_height_m <= cfg.max_top_height_m):
            found = _floor_points(objects[i].mask, frame, floor, objects[i].box_px)
            if found is not None:
                feet[i] = _footprint(found[0], found[1], found[3])
        for group, length, width in _groups(feet, objects, frame.depth_m, cfg):
            top = max(objects[i].top_height_m for i in group)
            if _size_verdict(length, width, top, cfg)[0] and not _stands_up(
                [feet[i] for i in group], cfg
            ):
                mask = np.logical_or.reduce([objects[i].mask for i in group])
                main = max(group, key=lambda i: objects[i].n_points)
                boxes = np.array([objects[i].box_px for i in group], np.float64)
                box = _float_box((*boxes[:, :2].min(axis=0), *boxes[:, 2:].max(axis=0)))
                dev = _body_deviation(length, width, cfg)
                out.append(PersonCandidate(box, "depth", main, mask, tuple(group), dev, length))
    for i in seen:
        o = objects[i]
        if is_person_sized(o, cfg)[0] and not (i in feet and _stands_up([feet[i]], cfg)):
            length, width = _length_width(o)
            dev = _body_deviation(length, width, cfg)
            box = _float_box(o.box_px)
            out.append(PersonCandidate(box, "depth", i, o.mask, (i,), dev, length))
    return out


def _floor_points(
    mask: np.ndarray,
    frame: Frame,
    floor: FloorPlane,
    box_px: tuple[int, int, int, int] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """Subsampled mask pixels with depth: (pixels (N, 2), floor coordinates (N, 2), camera
    points (N, 3), heights (N,)); None when fewer than `_MIN_FLOOR_VIEW_POINTS`.

    ``box_px``: (x0, y0, x1, y1), x1 and y1 exclusive, holding every pixel of ``mask`` (a
    `DepthObject`'s box): only the mask inside it is scanned. The pixels are every
    `_MASK_STRIDE_PX`-th row and column of the image, in row-major order, either way.
    """
    assert frame.depth_m is not None  # the callers take only frames with depth
    s = _MASK_STRIDE_PX
    r0, c0 = 0, 0
    if box_px is not None:
        # The first multiples of the stride in the box: the same grid as the whole image's.
        r0, c0 = (max(0, -(-int(v) // s) * s) for v in (box_px[1], box_px[0]))
        mask = mask[r0 : max(r0, int(box_px[3])), c0 : max(c0, int(box_px[2]))]
    ys, xs = np.nonzero(mask[::s, ::s])
    ys, xs = ys * s + r0, xs * s + c0
    z = frame.depth_m[ys, xs].astype(np.float64)
    ok = np.isfinite(z) & (z > 0)
    if ok.sum() < _MIN_FLOOR_VIEW_POINTS:
        return None
    p = backproject_pixels(xs[ok], ys[ok], z[ok], frame.intrinsics)
    e1, e2 = floor_basis(floor.normal_camera)
    px = np.stack([xs[ok], ys[ok]], axis=1).astype(np.float64)
    return px, np.stack([p @ e1, p @ e2], axis=1), p, floor.height_above_m(p)


@lru_cache(maxsize=1)
def default_pose_estimator() -> PoseEstimator:
    """The bundled pose model, loaded once."""
    return PoseEstimator()


@dataclass(frozen=True)
class _View:
    """One rotated crop: crop pixel (x, y, 1) -> frame pixel (homogeneous) by ``crop_to_frame``."""

    crop_to_frame: np.ndarray  # (3, 3) float64 homography
    size_wh_px: tuple[int, int]
    rotation_deg: float


def _axes_to_try(
    length: float, width: float, major: np.ndarray, minor: np.ndarray
) -> list[tuple[np.ndarray, bool]]:
    """Feet directions to try: along the long axis both ways, or all four for a squat shape."""
    if length >= _ELONGATED_RATIO * width:
        return [(major, True), (-major, True)]
    return [(major, True), (-major, True), (minor, False), (-minor, False)]


def _rotation_deg(feet_dir_px: np.ndarray) -> float:
    return math.degrees(math.atan2(-feet_dir_px[0], feet_dir_px[1]))


def _image_views(c: PersonCandidate, margin: float) -> list[_View]:
    """Crops of the image turned so the candidate's long axis is vertical (its box or mask)."""
    x0, y0, x1, y1 = c.box_px
    if c.mask is not None and c.mask.any():
        ys, xs = np.nonzero(c.mask[::_MASK_STRIDE_PX, ::_MASK_STRIDE_PX])
        pts = np.stack([xs, ys], axis=1).astype(np.float64) * _MASK_STRIDE_PX
        center, major, minor, length, width = _principal(pts)
        length, width = length + _MASK_STRIDE_PX, width + _MASK_STRIDE_PX
    else:
        center = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
        length, width = y1 - y0, x1 - x0
        major, minor = np.array([0.0, 1.0]), np.array([1.0, 0.0])
        if width > length:
            length, width, major, minor = width, length, minor, major
    if c.source == "rgb" and (y1 - y0) >= _ELONGATED_RATIO * (x1 - x0):
        axes = [(np.array([0.0, 1.0]), True)]  # an upright person box: feet down, as detected
    else:
        axes = _axes_to_try(length, width, major, minor)
    views = []
    for d, along_major in axes:
        h_px, w_px = (length, width) if along_major else (width, length)
        h_px, w_px = max(2, round(h_px * (1 + 2 * margin))), max(2, round(w_px * (1 + 2 * margin)))
        ey = d / np.linalg.norm(d)  # crop y axis (towards the feet) along d
        ex = np.array([ey[1], -ey[0]])  # a rotation, not a mirror
        t = center - (w_px / 2) * ex - (h_px / 2) * ey
        m = np.array([[ex[0], ey[0], t[0]], [ex[1], ey[1], t[1]], [0.0, 0.0, 1.0]])
        views.append(_View(m, (w_px, h_px), _rotation_deg(ey)))
    return views


def _principal(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    """Centre, major and minor unit axes and robust extents along them of (N, 2) points."""
    pts = np.ascontiguousarray(pts)
    center = mean_rows(pts)
    d = pts - center
    _, evecs = np.linalg.eigh(covariance_2(d) + 1e-12 * np.eye(2))
    major, minor = evecs[:, 1], evecs[:, 0]
    lo, hi = _EXTENT_PERCENTILES
    (major_hi, major_lo), (minor_hi, minor_lo) = percentiles(
        np.stack([d @ major, d @ minor]), [hi, lo]
    )
    return center, major, minor, float(major_hi - major_lo), float(minor_hi - minor_lo)


def _floor_views(
    c: PersonCandidate, frame: Frame, floor: FloorPlane, cfg: PersonConfig
) -> list[_View] | None:
    """Crops of a depth candidate with its true proportions, its long axis vertical.

    The image is resampled on a plane through the candidate's visible surface that holds
    its long axis (along the floor): seen obliquely, a body lying along the view is
    foreshortened along its length, which lowers the pose model's scores. Across its
    length, a candidate with a flat top (``PersonConfig.round_top_share``) is resampled
    on the floor's plane (it is foreshortened across the view as the floor is); a round
    one, a body, on the direction square to the axis and to the camera's ray: a round
    body is as wide seen from the side as from above, and stretching it as a flat thing
    makes a body across the view seen from 2.5 m as wide as long, no longer a person to
    the pose model (``fallguard eval hazards --people``).

    None when the candidate has no mask or too little depth for it.
    """
    if c.mask is None or frame.depth_m is None or not floor.found:
        return None
    found = _floor_points(c.mask, frame, floor)
    if found is None:
        return None
    px, on_floor, _, heights = found
    n = floor.normal_camera
    e1, e2 = floor_basis(n)
    center2, major2, minor2, length, width = _principal(on_floor)
    height, top = (float(h) for h in percentiles(heights, [50.0, _TOP_PERCENTILE]))
    round_across = top - height >= cfg.round_top_share * width
    origin = center2[0] * e1 + center2[1] * e2 - (floor.offset_camera_m - height) * n
    major3 = major2[0] * e1 + major2[1] * e2
    minor3 = minor2[0] * e1 + minor2[1] * e2
    # Crop resolution: the body's length in the image, in pixels, over its length in metres.
    length_px = _principal(px)[3]
    res_m = max(length, width) / max(_MIN_CROP_PX, length_px)
    k = frame.intrinsics.K
    views = []
    margin = cfg.crop_margin
    for d3, along_major in _axes_to_try(length, width, major3, minor3):
        h_m, w_m = (length, width) if along_major else (width, length)
        # At least a body's size, but at most twice the candidate's: a small thing is not
        # shown amid a body's size of floor.
        h_m = max(h_m * (1 + 2 * margin), min(cfg.min_crop_length_m, 2 * h_m))
        w_m = max(w_m * (1 + 2 * margin), min(cfg.min_crop_width_m, 2 * w_m))
        h_px, w_px = max(2, round(h_m / res_m)), max(2, round(w_m / res_m))
        across = _cross(n, d3)  # along the floor
        if round_across:
            square_on = _cross(origin, d3)  # square to the ray to the centre and the axis
            if np.linalg.norm(square_on) >= _PARALLEL_EPS * np.linalg.norm(origin):
                across = square_on  # (else the ray runs along the axis: keep the floor's)
        across /= np.linalg.norm(across)
        for ex3 in (across, -across):  # the one that does not mirror
            corner = origin - (w_px / 2) * res_m * ex3 - (h_px / 2) * res_m * d3
            hom = k @ np.stack([res_m * ex3, res_m * d3, corner], axis=1)
            jac = _jacobian(hom, w_px / 2, h_px / 2)
            if np.linalg.det(jac) > 0:
                break
        views.append(_View(hom, (w_px, h_px), _rotation_deg(jac[:, 1])))
    return views


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``numpy.cross`` of two 3-vectors, the same products and differences (np.cross costs
    tens of microseconds in argument handling)."""
    (a0, a1, a2), (b0, b1, b2) = a.tolist(), b.tolist()
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def _jacobian(hom: np.ndarray, x: float, y: float) -> np.ndarray:
    """2x2 derivative of the homography's image point with respect to crop (x, y)."""
    q = hom @ np.array([x, y, 1.0])
    jac: np.ndarray = (hom[:2, :2] * q[2] - np.outer(q[:2], hom[2, :2])) / q[2] ** 2
    return jac


def _depth_at(depth_m: np.ndarray, xy: np.ndarray, r: int, mask: np.ndarray | None) -> np.ndarray:
    """Median valid depth (m) in the (2 r + 1)-pixel square window at each of the points
    ``xy`` ((K, 2) pixels, rounded half to even), clipped to the image and, with ``mask``,
    to its pixels: (K,) float64, NaN where the window holds none."""
    h, w = depth_m.shape
    offsets = np.arange(-r, r + 1)
    centre = np.rint(xy).astype(np.int64)
    # (K, 2r+1) columns and rows of each window; the window is their outer product.
    us = centre[:, :1] + offsets
    vs = centre[:, 1:] + offsets
    inside = ((vs >= 0) & (vs < h))[:, :, None] & ((us >= 0) & (us < w))[:, None, :]
    vi = np.clip(vs, 0, h - 1)[:, :, None]
    ui = np.clip(us, 0, w - 1)[:, None, :]
    win = depth_m[vi, ui]
    ok = inside & np.isfinite(win) & (win > 0)
    if mask is not None:
        ok &= mask[vi, ui]
    k = len(xy)
    return medians(win.reshape(k, -1), ok.reshape(k, -1)).astype(np.float64)


def _place(
    frame: Frame, floor: FloorPlane, xy: np.ndarray, good: np.ndarray, c: PersonCandidate,
    cfg: PersonConfig,
) -> tuple[np.ndarray, str]:  # fmt: skip
    """Camera-frame keypoints (17, 3), NaN where unknown, and how they were placed."""
    pts = np.full((N_KEYPOINTS, 3), np.nan)
    # Depth inside the candidate's mask first; then anywhere at the keypoints: the
    # segmentation may have left part of the body out (a torso close below the camera
    # seen only from above, ruled out by its raised bottom).
    if frame.depth_m is not None:
        for mask in [c.mask, None] if c.mask is not None else [None]:
            z = np.full(N_KEYPOINTS, np.nan)
            z[good] = _depth_at(frame.depth_m, xy[good], cfg.depth_window_px, mask)
            if np.isfinite(z[list(TORSO)]).sum() >= cfg.min_depth_keypoints:
                ok = np.isfinite(z)
                pts[ok] = backproject_pixels(xy[ok, 0], xy[ok, 1], z[ok], frame.intrinsics)
                return pts, "depth"
    if not floor.found or not good.any():
        return pts, "none"
    # The lowest keypoint in the image stands on the floor; the body in the vertical
    # plane through that floor point, facing the camera.
    idx = np.flatnonzero(good)
    low = idx[np.argmax(xy[idx, 1])]
    foot = pixel_on_plane(xy[low, 0], xy[low, 1], frame.intrinsics, floor.normal_camera,
                          floor.offset_camera_m)  # fmt: skip
    if foot is None:
        return pts, "none"
    n = floor.normal_camera
    facing = foot - float(foot @ n) * n  # horizontal direction from camera to the foot
    norm = float(np.linalg.norm(facing))
    if norm < 1e-9:
        return pts, "none"
    facing /= norm
    for i in idx:
        ray = pixel_ray(xy[i, 0], xy[i, 1], frame.intrinsics)
        denom = float(ray @ facing)
        if denom > 1e-6:
            pts[i] = ray * (float(foot @ facing) / denom)
    return pts, "floor ray"


def _group_height(heights: np.ndarray, group: tuple[int, ...]) -> float:
    vals = heights[list(group)]
    vals = vals[np.isfinite(vals)]
    return float(np.median(vals)) if vals.size else math.nan


def posture_from_heights(heights_m: np.ndarray, cfg: PersonConfig) -> tuple[str, str]:
    """(posture, reason) from the (17,) keypoint heights above the floor (NaN: unknown)."""
    head, sh, hip = (_group_height(heights_m, g) for g in (HEAD, SHOULDERS, HIPS))
    named = [(n, h) for n, h in (("head", head), ("shoulders", sh), ("hips", hip)) if h == h]
    if len(named) < 2 or (math.isnan(sh) and math.isnan(hip)):
        return UNKNOWN, "too few head, shoulder and hip keypoints to tell the posture"
    text = ", ".join(f"{n} {h:.2f} m" for n, h in named) + " above the floor"
    if max(h for _, h in named) <= cfg.lying_max_height_m:
        return LYING, f"{text} (all <= {cfg.lying_max_height_m} m)"
    upper = max(h for n, h in named if n != "hips")
    if hip == hip and hip <= cfg.sitting_max_hip_height_m and upper > cfg.lying_max_height_m:
        return SITTING_ON_FLOOR, f"{text} (hips <= {cfg.sitting_max_hip_height_m} m, upper body up)"
    if hip != hip and sh == sh and cfg.lying_max_height_m < sh <= cfg.sitting_max_shoulder_height_m:
        why = f"no hips, shoulders <= {cfg.sitting_max_shoulder_height_m} m, upper body up"
        return SITTING_ON_FLOOR, f"{text} ({why})"
    return STANDING, f"{text} (hips or upper body above the floor)"


def candidate_position_world_m(
    members: Sequence[int], objects: Sequence[DepthObject]
) -> np.ndarray | None:
    """Mean world centroid (3,) of the depth objects ``members`` (indices into
    ``objects``), weighted by their points; None when one has no world position."""
    points = []
    weights = []
    for i in members:
        c = objects[i].centroid_world_m
        if c is None:
            return None
        points.append(np.asarray(c, dtype=np.float64))
        weights.append(float(max(1, objects[i].n_points)))
    if not points:
        return None
    return np.average(np.stack(points), axis=0, weights=weights)


def find_people(
    frame: Frame,
    floor: FloorPlane,
    candidates: Sequence[PersonCandidate],
    estimator: PoseEstimator | None = None,
    config: PersonConfig | None = None,
    scores: dict[int, float] | None = None,
) -> list[PersonFinding]:
    """Run the pose model on the candidates; the people among them, placed in 3D.

    The candidates are tried most body-like first (person boxes, then by
    `PersonCandidate.body_deviation`), with at most ``config.max_pose_runs_per_frame``
    pose runs in all; a depth candidate whose objects all belong to one already found to be
    a person (a piece of a body found whole) is not tried.

    Parameters
    ----------
    frame : the RGB-D frame (depth optional).
    floor : the floor plane of the frame (heights are measured from it; not found: the
        posture is `UNKNOWN`).
    candidates : from `person_box_candidates` and `depth_candidates`.
    estimator : the pose model; None loads the bundled one once.
    config : thresholds; None takes the defaults.
    scores : when given, filled with the best pose score of every candidate tried (by
        its index in `candidates`), a person or not.

    Returns
    -------
    list of PersonFinding
        One per tried candidate whose best rotation scores ``config.min_person_score`` or
        more, in the candidates' order; of depth candidates that share a depth object, only
        the highest-scoring (one body).
    """
    cfg = config or PersonConfig()
    est = estimator or default_pose_estimator()
    order = sorted(
        range(len(candidates)),
        key=lambda k: (candidates[k].source != "rgb", candidates[k].body_deviation),
    )
    runs_left = cfg.max_pose_runs_per_frame
    found: dict[int, PersonFinding] = {}
    clear: list[set[int]] = []  # members of the depth candidates found to be a person
    for k in order:
        c = candidates[k]
        if runs_left <= 0:
            break
        if c.source == "depth" and any(set(c.members) <= m for m in clear):
            continue
        best, runs = _best_pose(frame, floor, c, est, cfg, runs_left)
        runs_left -= runs
        if best is not None and scores is not None:
            scores[k] = float(best[1].mean_score)
        if best is None or best[1].mean_score < cfg.min_person_score:
            continue
        found[k] = _finding(frame, floor, c, *best, cfg)
        if c.source == "depth":
            clear.append(set(c.members))
    return _one_per_body([found[k] for k in sorted(found)])


def _crop(frame: Frame, view: _View, scale: float = 1.0) -> np.ndarray:
    """The frame's colour resampled into ``view``'s crop (``scale`` times its size in
    pixels), grey outside the frame."""
    w, h = view.size_wh_px
    to_frame = view.crop_to_frame @ np.diag([1.0 / scale, 1.0 / scale, 1.0])
    crop: np.ndarray = cv2.warpPerspective(
        frame.color, to_frame, (max(1, round(w * scale)), max(1, round(h * scale))),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT,
        borderValue=(PAD_GREY, PAD_GREY, PAD_GREY),
    )  # fmt: skip
    return crop


def _pair_pose(frame: Frame, pair: tuple[_View, _View], est: PoseEstimator) -> tuple[int, Pose2D]:
    """One pose run on the two opposite rotations of a candidate side by side.

    Both crops (the same size, the body upright in one, upside down in the other) sit
    centred in the halves of one square, as wide as the taller crop and at least twice as
    wide as one: the single-person model places its person on the more person-like of
    the two, at the resolution of one crop alone (its padding to a square holds the other).
    The crops are resampled at most `_PAIR_OVERSAMPLING` times the model's input size
    (the model's own area resize then shrinks the square without aliasing).

    Returns (0 or 1: the rotation the pose is on, by the keypoints' summed confidence on
    each half; the pose in that rotation's crop pixels).
    """
    w, h = pair[0].size_wh_px
    scale = min(1.0, _PAIR_OVERSAMPLING * est.input_size_px / max(h, 2 * w))
    crops = [_crop(frame, view, scale) for view in pair]
    ch, cw = crops[0].shape[:2]
    side = max(ch, 2 * cw)
    half = side // 2
    canvas = np.full((side, side, 3), PAD_GREY, np.uint8)
    y0 = (side - ch) // 2
    x0s = [k * half + (half - cw) // 2 for k in range(2)]
    for crop, x0 in zip(crops, x0s, strict=True):
        canvas[y0 : y0 + ch, x0 : x0 + cw] = crop
    pose = est.estimate(canvas)
    on_right = pose.keypoints_px[:, 0] >= half
    k = int(pose.scores[on_right].sum() > pose.scores[~on_right].sum())
    shift = np.array([x0s[k], y0], np.float64)
    return k, Pose2D(keypoints_px=(pose.keypoints_px - shift) / scale, scores=pose.scores)


def _best_pose(
    frame: Frame, floor: FloorPlane, c: PersonCandidate, est: PoseEstimator, cfg: PersonConfig,
    max_runs: int,
) -> tuple[tuple[_View, Pose2D] | None, int]:  # fmt: skip
    """The best-scoring rotation of ``c`` (view and pose; None if none was run) among at
    most ``max_runs`` pose runs, and the number of runs made.

    An elongated candidate's two rotations (its long axis both ways) are one run with
    ``cfg.pair_rotations`` (`_pair_pose`); a pair scoring at least ``cfg.pair_min_score``
    but under ``cfg.min_person_score``, with at least ``cfg.pair_rerun_min_keypoints``
    confident keypoints, is run again on its chosen rotation alone (the copy beside it
    lowers the score of some bodies), and the higher score is kept. Otherwise
    (a squat candidate's four rotations: a sitting body scores much lower beside its
    copies, models/README.md) every rotation is one run, until one scores
    ``cfg.early_accept_score``.
    """
    views = _floor_views(c, frame, floor, cfg) if c.source == "depth" else None
    views = views or _image_views(c, cfg.crop_margin)
    paired = cfg.pair_rotations and len(views) == 2 and max_runs >= 1
    if paired and views[0].size_wh_px == views[1].size_wh_px:
        k, pose = _pair_pose(frame, (views[0], views[1]), est)
        unsure = cfg.pair_min_score <= pose.mean_score < cfg.min_person_score
        located = int(np.count_nonzero(pose.scores >= cfg.min_keypoint_score))
        if not unsure or located < cfg.pair_rerun_min_keypoints or max_runs < 2:
            return (views[k], pose), 1
        alone = est.estimate(_crop(frame, views[k]))
        return (views[k], alone if alone.mean_score > pose.mean_score else pose), 2
    best = None
    runs = 0
    for view in views[:max_runs]:
        pose = est.estimate(_crop(frame, view))
        runs += 1
        if best is None or pose.mean_score > best[1].mean_score:
            best = (view, pose)
        if pose.mean_score >= cfg.early_accept_score:
            break  # clearly a person the right way up: the other rotations cannot win
    return best, runs


def _finding(
    frame: Frame, floor: FloorPlane, c: PersonCandidate, view: _View, pose: Pose2D,
    cfg: PersonConfig,
) -> PersonFinding:  # fmt: skip
    """The person of candidate ``c`` from its best rotation: keypoints in 3D, posture."""
    q = np.c_[pose.keypoints_px, np.ones(N_KEYPOINTS)] @ view.crop_to_frame.T
    xy = q[:, :2] / q[:, 2:3]
    good = pose.scores >= cfg.min_keypoint_score
    pts, placed = _place(frame, floor, xy, good, c, cfg)
    heights = floor.height_above_m(pts) if floor.found else np.full(N_KEYPOINTS, np.nan)
    if floor.found:
        posture, reason = posture_from_heights(heights, cfg)
    else:
        posture, reason = UNKNOWN, f"no floor plane ({floor.reason}): no heights"
    if placed == "floor ray":
        reason += "; keypoints on the floor ray, no depth: less certain"
    return PersonFinding(
        candidate=c,
        score=pose.mean_score,
        rotation_deg=view.rotation_deg,
        keypoints_px=xy,
        keypoint_scores=pose.scores,
        keypoints_camera_m=pts,
        heights_above_floor_m=np.asarray(heights, np.float64),
        placed_from=placed,
        certain=placed == "depth",
        posture=posture,
        reason=reason,
    )


def _one_per_body(found: list[PersonFinding]) -> list[PersonFinding]:
    """``found`` without the depth findings that share a depth object with a
    higher-scoring one (a group of pieces and its largest piece tried alone)."""
    depth = [f for f in found if f.candidate.source == "depth"]

    def beaten(f: PersonFinding) -> bool:
        mine = set(f.candidate.members)
        return any(
            g is not f
            and mine & set(g.candidate.members)
            and (g.score, -depth.index(g)) > (f.score, -depth.index(f))
            for g in depth
        )

    return [f for f in found if f.candidate.source != "depth" or not beaten(f)]
