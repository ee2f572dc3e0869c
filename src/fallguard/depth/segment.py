"""Region growing on the organized cloud: connected components between edge pixels.

On the (downsampled) grid of candidate pixels (valid, above the floor margin):
1. depth jumps: a 4-neighbour link is cut when the step is larger than a surface at
   ``max_incidence_deg`` makes between neighbouring rays plus ``jump_k_sigma`` noise
   sigmas, or when it is not explained by either side's own slope (an occluding edge
   in front of a steep surface); blocks that straddle a jump are edges too;
2. concave creases: pixels where the surface bends concavely by more than
   ``concave_crease_deg`` and more than ``crease_k_sigma`` sigmas of that measure;
3. the edge pixels are dilated by one pixel (one missed link must not join two objects),
   the other candidates are labelled by 4-connected components (OpenCV, one pass), and
   components too small to be objects plus the edge pixels join the nearest region
   whose depth they continue.

Why the concavity test works on inverse depth: with ``w = 1/z`` every 3D plane is linear
in pixel coordinates, and the camera-facing surface of a convex object is a concave
function ``w(u, v)`` (the map (x, y, z) -> (u, v, 1/z) is projective and keeps convexity
in front of the camera). Where two objects, or an object and its support, meet, the
surface forms a valley: ``w`` has a positive change of slope. The edges of one box or the
side of a cylinder bend the other way and are grown across, so a box with three visible
faces stays one object while two stacked boxes are cut at their contact.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from fallguard.depth.config import DepthConfig


def block_mean_depth(
    depth_m: np.ndarray, valid: np.ndarray, stride_px: int, fx_px: float, config: DepthConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Depth of ``stride x stride`` blocks: the mean of their valid pixels; NaN where
    fewer than half the pixels are valid. Shape (H // s, W // s), float32.

    Also returns the blocks that straddle a depth jump (range above ``jump_k_sigma``
    sigmas plus the step of a surface at ``max_incidence_deg``), shape (H // s, W // s),
    bool: their mean is a point between two surfaces, so they are edges.
    """
    s = stride_px
    if s == 1:
        return np.where(valid, depth_m, np.nan).astype(np.float32), np.zeros(valid.shape, bool)
    h, w = depth_m.shape
    hh, ww = h // s, w // s
    v = valid[: hh * s, : ww * s]
    d = depth_m[: hh * s, : ww * s]
    # Invalid pixels are NaN (Frame's contract) or out of range: 0 for the sums and the
    # block maximum. Full-resolution temporaries live in per-thread scratch buffers: fresh
    # megabyte arrays each frame cost more in page faults than the maths.
    v8 = np.ascontiguousarray(v).view(np.uint8)
    z = scratch("block_z", d.shape, np.float32)
    z.fill(0.0)
    cv2.copyTo(d, v8, z)
    # OpenCV's area resize is the block mean.
    zs = cv2.resize(z, (ww, hh), interpolation=cv2.INTER_AREA)
    frac = _valid_fraction(v8, s)
    # Block min and max: pairwise over the block's rows (contiguous), then its columns.
    # fmin skips NaN, so the minimum needs no patched copy.
    zmin = _block_reduce(np.fmin, np.fmin, d, s)
    zmax = _block_reduce(cv2.max, np.maximum, z, s)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = zs / frac
    step = np.float32(s * np.tan(np.radians(config.max_incidence_deg)) / fx_px)
    # Range above k * sigma_z(zmin) + the slope step: (k s2 zmin + step) zmin + k s0.
    k = config.jump_k_sigma
    thr = zmin * np.float32(k * config.noise_sigma2_per_m)
    thr += step
    thr *= zmin
    thr += np.float32(k * config.noise_sigma0_m)
    zmax -= zmin
    with np.errstate(invalid="ignore"):
        straddle = zmax > thr
    enough = frac >= np.float32(0.5 - 1e-3 / (s * s))
    out[~enough] = np.nan
    return out, straddle & enough


def _valid_fraction(valid_u8: np.ndarray, s: int) -> np.ndarray:
    """Share of valid pixels in each ``s x s`` block of ``valid_u8`` (H, W) uint8 0 / 1
    (H, W multiples of s); (H // s, W // s) float32, the count over ``s * s`` (exact).

    The counts are uint8 sums over the block's rows, then its columns: a few passes over
    bytes, cheaper than an area resize of the flags.
    """
    area = s * s
    if area <= np.iinfo(np.uint8).max:
        count = _block_reduce(cv2.add, np.add, valid_u8, s)
    else:
        count = _block_reduce(np.add, np.add, valid_u8.astype(np.int32), s)
    frac: np.ndarray = count.astype(np.float32)
    frac /= np.float32(area)
    return frac


# A binary elementwise operation of numpy or OpenCV (whose stubs return cv2.typing.MatLike).
_BinaryOp = Callable[[np.ndarray, np.ndarray], Any]


def _block_reduce(op_rows: _BinaryOp, op_cols: _BinaryOp, img: np.ndarray, s: int) -> np.ndarray:
    """Reduction of the ``s x s`` blocks of ``img`` (H, W) -> (H // s, W // s) by binary
    operations: ``op_rows`` on whole rows (may be OpenCV's), ``op_cols`` on strided
    columns (numpy's)."""
    rows: np.ndarray = img
    if s > 1:
        rows = op_rows(img[0::s], img[1::s])
        for i in range(2, s):
            rows = op_rows(rows, img[i::s])
    out: np.ndarray = rows[:, 0::s]
    if s > 1:
        out = op_cols(rows[:, 0::s], rows[:, 1::s])
        for j in range(2, s):
            out = op_cols(out, rows[:, j::s])
    return out


_SCRATCH = threading.local()


def scratch(name: str, shape: tuple[int, ...], dtype: npt.DTypeLike) -> np.ndarray:
    """A reusable per-thread buffer (contents undefined); never returned to callers."""
    bufs = getattr(_SCRATCH, "bufs", None)
    if bufs is None:
        bufs = _SCRATCH.bufs = {}
    buf: np.ndarray | None = bufs.get(name)
    if buf is None or buf.shape != tuple(shape) or buf.dtype != dtype:
        buf = bufs[name] = np.empty(shape, dtype=dtype)
    return buf


def _box(img: np.ndarray, k: int) -> np.ndarray:
    return cv2.boxFilter(img, -1, (k, k), normalize=False, borderType=cv2.BORDER_CONSTANT)


def _shift_pairs(axis: int) -> tuple[tuple[slice, slice], tuple[slice, slice]]:
    """Index pairs (i, i + 1) along an axis of a 2-D array."""
    if axis == 1:
        return (slice(None), slice(0, -1)), (slice(None), slice(1, None))
    return (slice(0, -1), slice(None)), (slice(1, None), slice(None))


# The link and crease tests run on grids padded with non-candidates and flattened: a
# neighbour at (dr, dc) is then a fixed offset dr * width + dc, and every shifted operand
# is one contiguous run (row-by-row views cost numpy more on these grids).
# Rows and columns of padding wrap into each other harmlessly: they are not candidates
# and their inverse depth is NaN.


def continuity_links(
    z: np.ndarray,
    inv: np.ndarray,
    sigma: np.ndarray,
    candidate: np.ndarray,
    fx_px: float,
    config: DepthConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """4-neighbour links between candidates whose depths are continuous.

    All inputs are (H, W) grids with a border of at least one non-candidate pixel:
    ``z`` float32 is the depth of the candidates (1 elsewhere), ``inv`` its inverse (NaN
    off the candidates) and ``sigma`` its noise (metres). A link (i, i + 1) is cut when
    the depth step is larger than a surface at ``max_incidence_deg`` makes, or when the
    inverse-depth step lies outside the range of the two sides' own slopes
    (``w[i] - w[i-1]`` and ``w[i+2] - w[i+1]``) by more than ``jump_k_sigma`` noise
    sigmas: an occluding edge, even a small one in front of a steep surface (a crease,
    convex or concave, steps between the two slopes).

    Returns ``right`` and ``down`` (H, W) bool: the link from each pixel to its right and
    lower neighbour (False on the border).
    """
    step = np.float32(np.tan(np.radians(config.max_incidence_deg)) / fx_px)
    thr = z * step + np.float32(config.jump_k_sigma * np.sqrt(2.0)) * sigma
    # Noise of a second difference of inverse depth (sigma_z / z^2, three samples).
    thr_w = np.float32(config.jump_k_sigma * np.sqrt(6.0)) * sigma / (z * z)
    zf, tf, twf, wf = (x.ravel() for x in (z, thr, thr_w, inv))
    cf = candidate.ravel()
    n = zf.size
    out = []
    for off in (1, z.shape[1]):  # right, down
        # Links j -> j + off for j in [off, n - 2 off): both slopes exist in the array.
        a, b = slice(off, n - 2 * off), slice(2 * off, n - off)
        dz = np.subtract(zf[a], zf[b])
        np.abs(dz, out=dz)
        ok = cf[a] & cf[b]
        ok &= dz <= np.maximum(tf[a], tf[b])
        # diff[j] = w[j + off] - w[j]: link j's own step is diff[j], the slopes on its
        # two sides diff[j - off] and diff[j + off] (NaN without a side).
        diff = wf[off:] - wf[:-off]
        dw, s_l, s_r = diff[a], diff[0 : n - 3 * off], diff[2 * off : n - off]
        tw = np.maximum(twf[a], twf[b])
        hi = np.fmax(s_l, s_r)
        hi += tw
        lo = np.fmin(s_l, s_r)
        lo -= tw
        # A crease (convex or concave) steps between the two slopes; a jump outside both.
        with np.errstate(invalid="ignore"):
            jump = dw > hi  # no slope on either side: NaN, no cut
            jump |= dw < lo
        ok &= ~jump
        link = np.zeros(n, dtype=bool)
        link[a] = ok
        out.append(link.reshape(z.shape))
    return out[0], out[1]


def _smoothed_inverse_depth(
    inv: np.ndarray, smooth_mask: np.ndarray, window_px: int, window_fill: float
) -> np.ndarray:
    """Box mean (``window_px`` square) of ``inv`` (H, W) float32 over ``smooth_mask``
    (H, W) bool; (H, W) float32, NaN off the mask and where the window holds fewer than
    ``window_fill`` of its pixels."""
    m32 = smooth_mask.astype(np.float32)
    cnt = _box(m32, window_px)
    full_window = np.float32(window_px * window_px * window_fill)
    with np.errstate(invalid="ignore", divide="ignore"):
        wb: np.ndarray = _box(inv * m32, window_px) / cnt
    # Windows cut by the outline are biased (their mean sits off-centre): no crease there.
    wb[~smooth_mask | (cnt < full_window)] = np.nan
    return wb


def _crease_scales(
    z_m: np.ndarray,
    sigma_m: np.ndarray,
    steps_px: tuple[int, ...],
    fx_px: float,
    config: DepthConfig,
) -> dict[int, np.ndarray]:
    """Per stencil step, the factor that turns a second difference of smoothed inverse
    depth into the bend over its crease threshold; (N,) float32 each.

    ``z_m`` and ``sigma_m`` are (N,) float32 depths and their noise. ``sigma_z / z^2`` is
    the noise of inverse depth; the bend measure kappa scales it by ``fx * z``.
    """
    noise = np.float32(fx_px) * sigma_m / z_m
    sin_min = np.float32(np.sin(np.radians(config.concave_crease_deg)))
    k = config.smooth_window_px
    scale = {}
    for step in steps_px:
        thr = noise * np.float32(config.crease_k_sigma * _noise_gain(k, step))
        np.maximum(thr, sin_min, out=thr)
        scale[step] = (np.float32(fx_px / step) * z_m) / thr
    return scale


def concave_creases(
    z: np.ndarray,
    inv: np.ndarray,
    sigma: np.ndarray,
    candidate: np.ndarray,
    smooth_mask: np.ndarray,
    fx_px: float,
    config: DepthConfig,
    window_fill: float = 1.0,
) -> np.ndarray:
    """Pixels where the surface bends concavely (a valley seen from the camera).

    ``z``, ``sigma`` as in :func:`continuity_links` and ``inv`` = 1 / z (finite), on
    grids with a border of at least ``crease_step_px + 1`` non-candidate pixels. The
    inverse depth is
    box-smoothed over ``smooth_mask`` (candidates away from depth jumps, so that no
    surface is smoothed into another); the largest eigenvalue of its Hessian (step
    ``crease_step_px``) times ``fx * z * step`` is the change of the surface's normalized
    slope across the pixel, about the sine of the bend angle. A pixel is a crease when
    that exceeds both ``sin(concave_crease_deg)`` and ``crease_k_sigma`` times its noise
    (from the depth noise model). Returns (H, W) bool.
    """
    k = config.smooth_window_px
    s = config.crease_step_px
    wb = _smoothed_inverse_depth(inv, smooth_mask, k, window_fill)
    width = wb.shape[1]
    wf = wb.ravel()
    # The rows that may hold candidates: [s + 1, H - s - 1), flattened.
    lo_i, hi_i = (s + 1) * width, wf.size - (s + 1) * width

    def at(dr: int, dc: int) -> np.ndarray:
        o = dr * width + dc
        return wf[lo_i + o : hi_i + o]

    steps = (s, 1) if s > 1 else (1,)
    scale = _crease_scales(z.ravel()[lo_i:hi_i], sigma.ravel()[lo_i:hi_i], steps, fx_px, config)
    c2 = 2.0 * at(0, 0)
    ratio = np.zeros(c2.shape, dtype=np.float32)
    # Directional second differences along rows, columns and both diagonals; where the
    # long stencil leaves the surface (near its outline), the one-pixel stencil decides.
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        inv_len = np.float32(1.0 / np.hypot(dr, dc))
        best = None
        for step in steps:
            r = at(dr * step, dc * step) + at(-dr * step, -dc * step)
            r -= c2
            r *= scale[step]
            if inv_len != 1.0:
                r *= inv_len
            if best is None:
                best = r
            else:
                # OpenCV's masked copy: numpy's is slower on scattered masks.
                cv2.copyTo(r, np.isnan(best).view(np.uint8), best)
        assert best is not None  # steps is never empty
        np.fmax(ratio, best, out=ratio)
    crease = np.zeros(wf.size, dtype=bool)
    crease[lo_i:hi_i] = ratio > 1.0
    return candidate & crease.reshape(wb.shape)


@functools.lru_cache(maxsize=64)
def _noise_gain(window_px: int, step_px: int) -> float:
    """Noise of ``d2 / step`` of a ``window x window`` box mean, per unit white noise."""
    box = np.ones(window_px) / window_px
    stencil = np.zeros(2 * step_px + 1)
    stencil[[0, -1]] = 1.0
    stencil[step_px] = -2.0
    kern = np.convolve(box, stencil) / step_px
    return float(np.sqrt(np.sum(kern**2) / window_px))


def link_masks(
    depth_m: np.ndarray, candidate: np.ndarray, fx_px: float, config: DepthConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Ends of cut continuity links and concave-crease pixels of a grid.

    Returns the pixels at either end of a cut 4-neighbour link (depth jumps) and the
    crease pixels, both (h, w) bool.
    """
    h, w = candidate.shape
    p = max(1, config.crease_step_px) + 1  # the border the flattened stencils need
    inner = (slice(p, p + h), slice(p, p + w))
    cand = np.zeros((h + 2 * p, w + 2 * p), dtype=bool)
    cand[inner] = candidate
    cand_u8 = cand.view(np.uint8)
    z = np.ones(cand.shape, dtype=np.float32)
    cv2.copyTo(np.ascontiguousarray(depth_m, dtype=np.float32), candidate.view(np.uint8), z[inner])
    inv = np.float32(1.0) / z
    inv_nan = np.full(cand.shape, np.nan, dtype=np.float32)
    cv2.copyTo(inv, cand_u8, inv_nan)
    sigma = config.sigma_z_m(z)
    right, down = continuity_links(z, inv_nan, sigma, cand, fx_px, config)
    ends = np.zeros(cand.shape, dtype=bool)
    for link, axis in ((right, 1), (down, 0)):
        a, b = _shift_pairs(axis)
        cut = cand[a] & cand[b]
        cut &= ~link[a]
        ends[a] |= cut
        ends[b] |= cut
    # Pixels at a depth jump, and the half window next to them, are not smoothed over.
    r = config.smooth_window_px // 2
    jump = ends
    if r > 0:
        jump = cv2.dilate(ends.view(np.uint8), np.ones((2 * r + 1, 2 * r + 1), np.uint8)) > 0
    crease = concave_creases(z, inv, sigma, cand, cand & ~jump, fx_px, config)
    return ends[inner], crease[inner]


def grow_regions(
    depth_m: np.ndarray,
    candidate: np.ndarray,
    fx_px: float,
    config: DepthConfig,
    edges: np.ndarray | None = None,
    min_seed_px: int = 1,
) -> tuple[np.ndarray, int]:
    """Region growing on a depth grid.

    Edge pixels are the ends of cut links (depth jumps), concave creases and the given
    ``edges`` (e.g. blocks straddling a jump), dilated by one pixel so that a single
    missed link cannot join two regions. Regions are the 4-connected components of the
    remaining candidates; edge pixels then join the nearest region within
    ``smooth_window_px + crease_step_px`` pixels whose depth continues theirs.

    Returns
    -------
    labels : ndarray, shape (h, w), uint16 (int32 from 65535 regions on)
        0 for non-candidates, 1..n for regions (in no particular order). Every region
        holds at least ``min_seed_px`` pixels (its seed).
    n : int
        Number of regions.
    """
    labels, n, _ = grow_regions_with_partial(
        depth_m, candidate, fx_px, config, edges, min_seed_px, min_seed_px
    )
    return labels, n


def grow_regions_with_partial(
    depth_m: np.ndarray,
    candidate: np.ndarray,
    fx_px: float,
    config: DepthConfig,
    edges: np.ndarray | None,
    min_seed_px: int,
    min_partial_seed_px: int,
) -> tuple[np.ndarray, int, int]:
    """:func:`grow_regions`, then regions from the smaller seeds that no region took.

    A component of at least ``min_partial_seed_px`` (and fewer than ``min_seed_px``)
    edge-free pixels that is left over after the regions have grown (its depth continues
    none of them: a thing mostly hidden, whose visible strip the edges around it cut
    down) seeds a region of its own, grown from its edge pixels the same way. Only the
    pixels no region took join these: the regions of the full seeds stay as they are.

    Returns
    -------
    labels : ndarray, shape (h, w), uint16 or int32
        1..n_full for the regions of full seeds, n_full + 1..n for the partial ones.
    n, n_full : int
    """
    edge, crease = link_masks(depth_m, candidate, fx_px, config)
    edge |= crease
    if edges is not None:
        edge |= edges
    edge = cv2.dilate(edge.view(np.uint8), np.ones((3, 3), np.uint8)).view(bool)
    nodes = (candidate & ~edge).view(np.uint8)
    labels, n = _seed_labels(nodes, min_seed_px)
    todo = candidate & (labels == 0)
    if n and todo.any():
        _join_nearest_seed(labels, todo, depth_m, fx_px, config)
    if min_partial_seed_px >= min_seed_px:
        return labels, n, n
    left = nodes.view(bool) & (labels == 0)
    partial, n_partial = _seed_labels(left.view(np.uint8), min_partial_seed_px)
    if n_partial == 0:
        return labels, n, n
    total = n + n_partial
    out: np.ndarray = labels.astype(np.uint16 if total < np.iinfo(np.uint16).max else np.int32)
    seeded = partial > 0
    out[seeded] = partial[seeded].astype(np.int64) + n
    todo = candidate & (out == 0)
    if todo.any():
        # Every region competes for the pixels left over, but only those nearest a
        # partial seed join: the regions of full seeds keep the pixels they had.
        joined: np.ndarray = out.copy()
        _join_nearest_seed(joined, todo, depth_m, fx_px, config)
        take = todo & (joined > n)
        out[take] = joined[take]
    return out, total, n


def labelled_components(mask_u8: np.ndarray, connectivity: int) -> tuple[np.ndarray, np.ndarray]:
    """Connected components of ``mask_u8`` (h, w) uint8 0 / 1 (``connectivity`` 4 or 8):
    the labels (h, w), 0 for the background and 1..n-1 for the components, uint16 when
    the grid cannot hold 65535 components (int32 else), and the pixels of each label
    (n,) int64 (label 0: the background).

    OpenCV's labelling without its statistics (their centroids cost several times the
    labelling) and a histogram of the labels for the areas.
    """
    h, w = mask_u8.shape
    # The most components a grid can hold: a checkerboard (4) or isolated pixels (8).
    most = (h * w + 1) // 2 if connectivity == 4 else -(-h // 2) * -(-w // 2)
    small = most < np.iinfo(np.uint16).max
    ltype = cv2.CV_16U if small else cv2.CV_32S
    n, labels = cv2.connectedComponents(mask_u8, connectivity=connectivity, ltype=ltype)
    areas: np.ndarray
    if small:
        # Float bins of width 1 over [0, n): exact counts (a grid has far fewer than 2**24).
        hist = cv2.calcHist([labels], [0], None, [n], [0, n])
        areas = hist.ravel().astype(np.int64)
    else:
        areas = np.bincount(labels.ravel(), minlength=n)
    return labels, areas


def _seed_labels(nodes: np.ndarray, min_seed_px: int) -> tuple[np.ndarray, int]:
    """The 4-connected components of ``nodes`` (h, w) uint8 0/1 with ``min_seed_px``
    pixels or more, labelled 1..n (uint16, int32 from 65535 on; 0 elsewhere), and n.

    Smaller components (strips cut off by edges) are not seeds: they join the region
    they continue, like the edge pixels.
    """
    labels, areas = labelled_components(nodes, 4)
    n = len(areas)
    keep = areas >= min_seed_px
    keep[0] = False
    n_kept = int(keep.sum())
    remap = np.zeros(n, dtype=np.uint16 if n_kept < np.iinfo(np.uint16).max else np.int32)
    remap[keep] = np.arange(1, n_kept + 1)
    return remap.take(labels), n_kept  # take: cheaper than fancy indexing here


def _join_nearest_seed(
    labels: np.ndarray, todo: np.ndarray, depth_m: np.ndarray, fx_px: float, config: DepthConfig
) -> None:
    """Give each ``todo`` pixel (h, w) bool the label of its nearest seed pixel, in place,
    when that is within ``smooth_window_px + crease_step_px`` pixels and its depth
    continues the pixel's (``depth_m`` (h, w) float32 metres)."""
    # Nearest seed pixel of every pixel: OpenCV numbers the seeds (zeros of the source)
    # in raster order, so its label image indexes the seeds' flat positions.
    seeds = labels > 0
    dist, nearest = cv2.distanceTransformWithLabels(
        (~seeds).view(np.uint8), cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL
    )
    join_px = config.smooth_window_px + config.crease_step_px
    todo &= dist <= np.float32(join_px)
    idx = np.flatnonzero(todo)  # flat positions: gathers on contiguous rows
    seed_pos = np.flatnonzero(seeds)
    src = seed_pos[nearest.ravel()[idx] - 1]
    z = np.ascontiguousarray(depth_m).ravel()
    zn = z[src]
    d = dist.ravel()[idx]
    step = np.float32(np.tan(np.radians(config.max_incidence_deg)) / fx_px)
    with np.errstate(invalid="ignore"):
        thr = (zn * step + np.float32(config.jump_k_sigma) * config.sigma_z_m(zn)) * d
        ok = np.abs(z[idx] - zn) <= thr
    flat = labels.ravel()
    flat[idx[ok]] = flat[src[ok]]
