"""Depth cleaning before segmentation: speckles, and the ramp beside large no-depth regions.

Speckles (:func:`speckles`) are small islands of depth amid a region without depth;
they are no candidates.

Stereo matching smooths depth over its window, and registering depth to the colour
image leaves a band without depth along the image border; next to such a large hole the
depth that remains bends towards the camera, so a flat floor seems to rise towards the
hole by centimetres. A real object does not rise towards the place where depth stops: its
surface is where it is, wherever the hole lies. So a candidate patch (cells above the
floor margin) within ``hole_band_m`` of a large hole, measured on the surface, whose
height falls with the distance from the hole by more than ``hole_ramp_k_sigma`` noise
sigmas is that artefact, and is no candidate.

Flying pixels between two surfaces (stereo matching windows, ToF mixed pixels) are the
grid blocks that straddle a depth jump (:func:`fallguard.depth.segment.block_mean_depth`):
they are edges, never seeds, and join a region only when their depth continues it.
"""

from __future__ import annotations

import cv2
import numpy as np

from fallguard.depth.config import DepthConfig
from fallguard.depth.segment import labelled_components
from fallguard.frame import CameraIntrinsics


def speckles(valid: np.ndarray, config: DepthConfig) -> np.ndarray:
    """Islands of valid depth (8-connected) smaller than ``speckle_max_frac`` of the
    grid and surrounded by invalid depth: stereo mismatches and ToF mixed pixels in a
    region without depth, never a surface standing on the floor (which stays connected
    to the floor's depth around it). ``valid`` (h, w) bool -> (h, w) bool."""
    labels, areas = labelled_components(valid.view(np.uint8), 8)
    small = areas < config.speckle_max_frac * valid.size
    small[0] = False  # the invalid pixels
    if not small.any():
        return np.zeros(valid.shape, dtype=bool)
    out: np.ndarray = small.take(labels)
    return out


def large_holes(valid: np.ndarray, config: DepthConfig) -> np.ndarray:
    """Invalid regions (8-connected) of at least ``hole_min_area_frac`` of the grid;
    ``valid`` (h, w) bool -> (h, w) bool."""
    labels, areas = labelled_components((~valid).view(np.uint8), 8)
    big = areas >= config.hole_min_area_frac * valid.size
    big[0] = False  # the valid pixels
    if not big.any():
        return np.zeros(valid.shape, dtype=bool)
    out: np.ndarray = big.take(labels)
    return out


def side_bands(valid: np.ndarray, config: DepthConfig) -> np.ndarray:
    """The no-depth bands along the left and right image border: the runs of columns
    from either border, at most ``border_band_frac`` of the width, with less than
    ``1 - border_band_invalid_frac`` of their cells valid; ``valid`` (h, w) bool -> (h, w)
    bool.

    A registration band runs the whole height of the image; a hole that only reaches the
    border (a thing's shadow, a window, a black sofa) is not one. Only the sides: moving
    away from a side band is moving along the floor beside things, whose height does not
    change with it; moving away from a hole above or below a thing in the image is
    moving up or down the thing.
    """
    out = np.zeros(valid.shape, dtype=bool)
    width = max(1, round(config.border_band_frac * valid.shape[1]))
    invalid = 1.0 - valid.mean(axis=0)
    full = invalid >= config.border_band_invalid_frac
    left = _run_length(full[:width])
    right = _run_length(full[::-1][:width])
    out[:, :left] = True
    out[:, valid.shape[1] - right :] = True
    return out


def _run_length(flags: np.ndarray) -> int:
    """Length of the run of True at the start of ``flags`` (N,) bool."""
    return len(flags) if flags.all() else int(np.argmin(flags))


def _sigma_h_m(depth_m: np.ndarray, camera_height_m: float, config: DepthConfig) -> np.ndarray:
    """Height noise (m) of floor points at ``depth_m`` (any shape): ``sigma_z * h / z``."""
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_n = np.minimum(1.0, camera_height_m / depth_m)
    out: np.ndarray = (config.noise_sigma0_m + config.noise_sigma2_per_m * depth_m**2) * cos_n
    return out


def _grow_ramp(
    near: np.ndarray,
    holes: np.ndarray,
    gaps: np.ndarray,
    heights_m: np.ndarray,
    rise_m: np.ndarray,
    limit: int,
) -> np.ndarray:
    """Cells of ``near`` reached from ``holes`` through 8-neighbours, never more than
    ``rise_m`` above the lowest height on the way from the hole: the surface falls (or
    stays, within the noise) moving away from the hole. Bounding the rise by the lowest
    height on the way, not by the last step, keeps the growth from climbing step by step
    up an object's smoothed edge onto its top (a brick stack seen at 2.5 m by stereo at
    848x480). Small invalid ``gaps`` are crossed, carrying the lowest height before them.
    At most ``limit`` steps; all (h, w) arrays, heights float32. Beyond the grid there is
    no height (OpenCV's default border for a dilation is the lowest finite float, which
    a gap on the border would cross, and be used up without a height to carry)."""
    out: np.ndarray = near.copy()  # cells of near in holes count as reached
    # Only the cells that may be reached change, and only their 8-neighbours are read:
    # the growth runs on their bounding box with one cell around it (each step costs a
    # few passes over it, and a ramp takes tens of steps).
    box = _bounding_box((near | gaps) & ~holes, pad=1)
    if box is None:
        return out
    holes, near, gaps = holes[box], near[box], gaps[box]
    lowest_m = np.asarray(heights_m - rise_m, dtype=np.float32)[box]
    heights_m = np.ascontiguousarray(heights_m[box], dtype=np.float32)
    kernel = np.ones((3, 3), np.uint8)
    # ``low``: the lowest height on the way from the hole of each reached cell, -inf where
    # not reached. Holes have no height: anything next to them may start a ramp.
    low = np.where(holes, np.float32(np.inf), np.float32(-np.inf)).astype(np.float32)
    # The cells not reached yet, as OpenCV's 0 / 255 masks updated in place (no fancy
    # indexing in the steps).
    not_holes = np.ascontiguousarray(~holes).view(np.uint8)
    open_near = cv2.bitwise_and(np.ascontiguousarray(near).view(np.uint8), not_holes)
    open_near *= np.uint8(255)
    open_gaps = cv2.bitwise_and(np.ascontiguousarray(gaps).view(np.uint8), not_holes)
    open_gaps *= np.uint8(255)
    any_gaps = cv2.countNonZero(open_gaps) > 0  # stereo frames rarely have small gaps
    top = np.empty_like(low)
    carried = np.empty_like(low)
    new = np.empty_like(open_near)
    cross = np.empty_like(open_gaps)
    no_height = np.full_like(low, -np.inf) if any_gaps else low
    for _ in range(limit):
        cv2.dilate(low, kernel, dst=top, borderType=cv2.BORDER_CONSTANT, borderValue=-np.inf)
        cv2.compare(top, lowest_m, cv2.CMP_GE, dst=new)
        cv2.bitwise_and(new, open_near, dst=new)
        any_new, any_cross = cv2.countNonZero(new) > 0, False
        if any_gaps:
            cv2.compare(top, no_height, cv2.CMP_GT, dst=cross)
            cv2.bitwise_and(cross, open_gaps, dst=cross)
            any_cross = cv2.countNonZero(cross) > 0
        if not (any_new or any_cross):
            break
        if any_new:
            cv2.bitwise_xor(open_near, new, dst=open_near)  # new lies in open_near
            cv2.min(top, heights_m, dst=carried)
            cv2.copyTo(carried, new, low)
        if any_cross:
            cv2.bitwise_xor(open_gaps, cross, dst=open_gaps)
            cv2.copyTo(top, cross, low)
    out[box] &= open_near == 0
    return out


def _bounding_box(mask: np.ndarray, pad: int) -> tuple[slice, slice] | None:
    """Rows and columns of the box of the True cells of ``mask`` (h, w) bool, grown by
    ``pad`` cells and cut to the grid; None when none is True."""
    rows = np.flatnonzero(mask.any(axis=1))
    if len(rows) == 0:
        return None
    cols = np.flatnonzero(mask.any(axis=0))
    r0, r1 = max(0, int(rows[0]) - pad), min(mask.shape[0], int(rows[-1]) + 1 + pad)
    c0, c1 = max(0, int(cols[0]) - pad), min(mask.shape[1], int(cols[-1]) + 1 + pad)
    return slice(r0, r1), slice(c0, c1)


def hole_ramp_cells(
    candidate: np.ndarray,
    valid: np.ndarray,
    depth_m: np.ndarray,
    heights_m: np.ndarray,
    intrinsics: CameraIntrinsics,
    normal: np.ndarray,
    camera_height_m: float,
    config: DepthConfig,
) -> np.ndarray:
    """The candidate cells of the ramp beside large holes (see the module doc).

    The ramp falls away from the hole by more than ``hole_ramp_k_sigma`` noise sigmas
    (height against the distance from the hole); an object's flat top does not. It is
    looked for within ``hole_band_m`` of every large hole (the image's left and right
    columns count as one) and within
    ``border_hole_band_m`` of the large holes that touch the image border (the
    registration or field-of-view band); off (nothing found) when both are 0.

    Parameters
    ----------
    candidate, valid : ndarray, shape (h, w), bool
        The grid's candidates (above the floor margin) and valid cells.
    depth_m, heights_m : ndarray, shape (h, w), float32
        Grid depth and height above the floor.
    intrinsics : CameraIntrinsics
        Of the grid.
    normal : ndarray, shape (3,)
        The floor's unit normal (camera frame).
    camera_height_m : float
        The camera's height above the floor (sets the height noise).
    config : DepthConfig
        With the noise model to use (the measured one).

    Returns
    -------
    ndarray, shape (h, w), bool
    """
    out = np.zeros(candidate.shape, dtype=bool)
    # Every large hole's band; the border holes' band where it is the wider.
    if config.hole_band_m > 0.0:
        holes = large_holes(valid, config)
        # The matching window runs off the image at its left and right sides as it runs
        # into a no-depth band, and the depth bends the same way there: the outer columns
        # count as the hole (a frame cut inside the band, a mode or camera without one).
        # Their own cells are no candidates.
        sides = np.zeros(valid.shape, dtype=bool)
        sides[:, [0, -1]] = valid[:, [0, -1]]
        holes |= sides
        out |= candidate & sides
        candidate = candidate & ~sides
        if holes.any():
            with np.errstate(invalid="ignore", divide="ignore"):
                band_px = np.float32(config.hole_band_m * intrinsics.fx_px) / depth_m
            out |= _ramp_cells(
                candidate, valid, holes, band_px, depth_m, heights_m, camera_height_m, config
            )
    elif config.border_ramp_frac > 0.0:
        holes = side_bands(valid, config)
        if holes.any():
            band_px = np.full(depth_m.shape, config.border_ramp_frac * valid.shape[1], np.float32)
            out |= _ramp_cells(
                candidate,
                valid,
                holes,
                band_px,
                depth_m,
                heights_m,
                camera_height_m,
                config,
                whole_patches=True,
            )
    return out


def _ramp_cells(
    candidate: np.ndarray,
    valid: np.ndarray,
    holes: np.ndarray,
    band_px: np.ndarray,
    depth_m: np.ndarray,
    heights_m: np.ndarray,
    camera_height_m: float,
    config: DepthConfig,
    whole_patches: bool = False,
) -> np.ndarray:
    """The candidate cells of the ramp within ``band_px`` (h, w) float32 grid cells of
    ``holes`` (h, w) bool; the other arguments as :func:`hole_ramp_cells`. With
    ``whole_patches`` only candidate patches (8-connected) that lie in the band as a
    whole and touch the hole (no gap crossed) are tested: what reaches out of it, or
    stands a gap away, is a thing beside the band, not the band's bend."""
    out = np.zeros(candidate.shape, dtype=bool)
    dist = cv2.distanceTransform((~holes).view(np.uint8), cv2.DIST_L2, 3)
    with np.errstate(invalid="ignore"):
        near = candidate & (dist <= band_px)
    if whole_patches and near.any():
        n, patches = cv2.connectedComponents(candidate.view(np.uint8), connectivity=8)
        reach_out = np.zeros(n, dtype=bool)
        reach_out[patches[candidate & ~near]] = True
        near &= ~reach_out[patches]
    if not near.any():
        return out
    sigma_h = _sigma_h_m(depth_m, camera_height_m, config).astype(np.float32)
    limit = int(max(0.0, float(band_px[near].max()))) + 1  # near cells have a finite band
    # Small gaps in the depth are crossed beside a stereo hole; the registration band's
    # bend starts at the band itself, and a thing a gap away from the band is apart from it.
    gaps = ~valid & ~holes & (dist <= band_px) & (not whole_patches)
    rise_m = np.float32(config.hole_ramp_max_rise_k_sigma) * sigma_h
    near = _grow_ramp(near, holes, gaps, heights_m, rise_m, limit)
    if not near.any():
        return out
    n, labels = cv2.connectedComponents(near.view(np.uint8), connectivity=8)
    lab = labels[near].astype(np.intp)
    d = dist[near].astype(np.float64)
    h = heights_m[near].astype(np.float64)
    z = depth_m[near].astype(np.float64)
    # Least-squares slope of height against distance from the hole, per patch, from sums.
    cnt = np.bincount(lab, minlength=n).astype(np.float64)
    sd, sh = np.bincount(lab, d, n), np.bincount(lab, h, n)
    sdd, sdh = np.bincount(lab, d * d, n), np.bincount(lab, d * h, n)
    dmin = np.full(n, np.inf)
    np.minimum.at(dmin, lab, d)
    dmax = np.zeros(n)
    np.maximum.at(dmax, lab, d)
    with np.errstate(invalid="ignore", divide="ignore"):
        var_d = sdd / cnt - (sd / cnt) ** 2
        slope = (sdh / cnt - (sd / cnt) * (sh / cnt)) / var_d
        sigma_c = _sigma_h_m(np.bincount(lab, z, n) / cnt, camera_height_m, config)
        fall = -slope * (dmax - dmin)
        ramp = (var_d > 0) & (fall > config.hole_ramp_k_sigma * sigma_c)
    ramp[0] = False
    out[near] = ramp[lab]
    return out
