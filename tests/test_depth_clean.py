"""Depth cleaning and the depth path's upsampling against plain reference versions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from fallguard.depth.clean import _grow_ramp, large_holes, speckles
from fallguard.depth.config import DepthConfig
from fallguard.depth.obstacles import _segmentation_box, _upsample_nearest
from fallguard.depth.segment import _valid_fraction, labelled_components


def _grow_ramp_reference(near, holes, gaps, heights, rise, limit):
    """The ramp growth step by step on plain boolean arrays (see ``_grow_ramp``)."""
    low = np.where(holes, np.inf, -np.inf).astype(np.float32)
    open_near, open_gaps = near & ~holes, gaps & ~holes
    for _ in range(limit):
        top = ndimage.maximum_filter(low, size=3, mode="constant", cval=-np.inf)
        with np.errstate(invalid="ignore"):
            new = open_near & (top >= heights - rise)
        cross = open_gaps & (top > -np.inf)
        if not (new.any() or cross.any()):
            break
        low[new] = np.minimum(top, heights)[new]
        low[cross] = top[cross]
        open_near &= ~new
        open_gaps &= ~cross
    return near & ~open_near


def _ramp_case(seed: int, gap_frac: float, confined: bool = False):
    rng = np.random.default_rng(seed)
    rows, cols = (int(x) for x in rng.integers(6, 50, 2))
    holes = np.zeros((rows, cols), dtype=bool)
    holes[:, : int(rng.integers(1, 4))] = True
    holes |= rng.random((rows, cols)) < 0.02
    gaps = (rng.random((rows, cols)) < gap_frac) & ~holes
    near = (rng.random((rows, cols)) < 0.8) & ~holes & ~gaps
    if confined:
        # Cells that may be reached only in a box (the growth runs on it): holes and
        # heights outside it, some touching it, must not change the result.
        r0, c0 = int(rng.integers(0, rows // 2)), int(rng.integers(0, cols // 2))
        r1, c1 = int(rng.integers(r0 + 1, rows + 1)), int(rng.integers(c0 + 1, cols + 1))
        inside = np.zeros((rows, cols), dtype=bool)
        inside[r0:r1, c0:c1] = True
        near &= inside
        gaps &= inside
    # A floor that falls away from the band on the left, with noise and invalid cells.
    slope = float(rng.uniform(0.0, 0.004))
    heights = rng.uniform(0.0, 0.03, (rows, cols)) - slope * np.arange(cols)[None, :]
    heights = heights.astype(np.float32)
    heights[rng.random((rows, cols)) < 0.05] = np.nan
    rise = np.full((rows, cols), rng.uniform(0.001, 0.04), dtype=np.float32)
    return near, holes, gaps, heights, rise, int(rng.integers(1, 40))


@pytest.mark.parametrize("confined", [False, True])
@pytest.mark.parametrize("gap_frac", [0.0, 0.05, 0.2])
@pytest.mark.parametrize("seed", range(12))
def test_grow_ramp_matches_the_stepwise_reference(
    seed: int, gap_frac: float, confined: bool
) -> None:
    near, holes, gaps, heights, rise, limit = _ramp_case(seed, gap_frac, confined)
    want = _grow_ramp_reference(near, holes, gaps, heights, rise, limit)
    got = _grow_ramp(near, holes, gaps, heights, rise, limit)
    assert np.array_equal(got, want)


def _grow_row(row_heights_m: list[float], rise_m: float, limit: int) -> np.ndarray:
    """`_grow_ramp` on three equal rows of heights beside a hole in column 0."""
    heights = np.array([row_heights_m] * 3, np.float32)
    holes = np.zeros(heights.shape, dtype=bool)
    holes[:, 0] = True
    rise = np.full(heights.shape, rise_m, np.float32)
    return _grow_ramp(~holes, holes, np.zeros_like(holes), heights, rise, limit)


def test_grow_ramp_reaches_a_falling_floor_and_stops_at_a_rise() -> None:
    # Hole in column 0; heights fall by 1 cm per column up to column 5, then rise by 5 cm.
    row = [0.0, 0.05, 0.04, 0.03, 0.02, 0.01, 0.06, 0.05]
    got = _grow_row(row, 0.005, 20)
    assert got[:, 1:6].all() and not got[:, 6:].any()
    # A step limit of 2 reaches two columns only.
    got = _grow_row(row, 0.005, 2)
    assert got[:, 1:3].all() and not got[:, 3:].any()


def test_grow_ramp_does_not_climb_a_smoothed_edge_onto_a_top() -> None:
    # A ramp falls from the hole (column 0) to the floor at 1 cm; then an object's edge,
    # smoothed by the stereo window, rises 0.4 cm per column onto its 5 cm top. A bound on
    # each step alone (0.5 cm) would let the growth climb onto the top and test the whole
    # patch as one ramp; the bound above the lowest height on the way (1 cm) stops it at
    # 2 cm.
    edge = [0.014, 0.018, 0.022, 0.026, 0.03, 0.034, 0.038, 0.042, 0.046, 0.05]
    got = _grow_row([0.0, 0.03, 0.02, 0.01, 0.01, *edge, 0.05, 0.05], 0.01, 30)
    assert got[:, 1:7].all() and not got[:, 7:].any()


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int32])
@pytest.mark.parametrize("stride", [1, 2, 3, 4, 8])
@pytest.mark.parametrize("extra", [(0, 0), (3, 1), (-2, -5)])
def test_upsample_nearest_repeats_each_cell(dtype, stride: int, extra: tuple[int, int]) -> None:
    rng = np.random.default_rng(stride)
    grid = rng.integers(0, 200, (7, 9)).astype(dtype)
    shape = (7 * stride + extra[0], 9 * stride + extra[1])
    want = np.zeros(shape, dtype=dtype)
    rep = np.repeat(np.repeat(grid, stride, axis=0), stride, axis=1)
    rows, cols = min(shape[0], rep.shape[0]), min(shape[1], rep.shape[1])
    want[:rows, :cols] = rep[:rows, :cols]
    got = _upsample_nearest(grid, stride, shape)
    assert got.dtype == dtype and np.array_equal(got, want)
    assert not np.shares_memory(got, grid)


@pytest.mark.parametrize("stride", [2, 3, 4, 16])
def test_valid_fraction_is_the_block_mean_of_the_flags(stride: int) -> None:
    rng = np.random.default_rng(stride)
    valid = rng.random((stride * 7, stride * 11)) < 0.6
    valid[:stride, :stride] = True  # a full block
    valid[-stride:, -stride:] = False  # an empty one
    want = valid.reshape(7, stride, 11, stride).mean(axis=(1, 3)).astype(np.float32)
    got = _valid_fraction(valid.view(np.uint8), stride)
    assert got.dtype == np.float32
    assert np.array_equal(got, want)
    assert got[0, 0] == 1.0 and got[-1, -1] == 0.0


@pytest.mark.parametrize("connectivity", [4, 8])
@pytest.mark.parametrize("shape", [(7, 9), (40, 60), (2, 300)])
@pytest.mark.parametrize("fill", [0.3, 0.6])
def test_labelled_components_match_scipy(connectivity: int, shape, fill: float) -> None:
    rng = np.random.default_rng(shape[0] * 100 + connectivity)
    mask = rng.random(shape) < fill
    labels, areas = labelled_components(mask.view(np.uint8), connectivity)
    structure = ndimage.generate_binary_structure(2, 1 if connectivity == 4 else 2)
    want, n = ndimage.label(mask, structure)
    assert labels.dtype == np.uint16  # these grids cannot hold 65535 components
    assert len(areas) == n + 1 and int(labels.max()) == n
    # The same partition (numbering may differ): each label is one scipy label.
    pairs = {(int(a), int(b)) for a, b in zip(labels.ravel(), want.ravel(), strict=True)}
    assert len(pairs) == n + 1
    assert np.array_equal(areas, np.bincount(labels.ravel().astype(np.intp), minlength=n + 1))
    assert areas[0] == np.count_nonzero(~mask)


def test_labelled_components_of_a_grid_too_large_for_16_bits() -> None:
    mask = np.zeros((2, 140000), dtype=np.uint8)
    mask[0, ::2] = 1  # 70000 isolated cells
    labels, areas = labelled_components(mask, 4)
    assert labels.dtype == np.int32
    assert len(areas) == 70001 and np.all(areas[1:] == 1) and areas[0] == mask.size - 70000


def _component_sizes(mask: np.ndarray) -> np.ndarray:
    """Each pixel's 8-connected component size in ``mask`` (0 outside it), by scipy."""
    labels, _ = ndimage.label(mask, ndimage.generate_binary_structure(2, 2))
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return sizes[labels]


@pytest.mark.parametrize("blobs", [0.002, 0.005, 0.01])
def test_speckles_and_large_holes_match_scipy(blobs: float) -> None:
    rng = np.random.default_rng(int(blobs * 1000))
    # Blobs of valid depth of many sizes, and single valid pixels scattered between them.
    valid = ndimage.binary_dilation(rng.random((90, 160)) < blobs, iterations=4)
    valid |= rng.random(valid.shape) < 0.01
    config = DepthConfig(speckle_max_frac=0.004, hole_min_area_frac=0.01)
    want_speckles = valid & (_component_sizes(valid) < config.speckle_max_frac * valid.size)
    hole_sizes = _component_sizes(~valid)
    want_holes = hole_sizes >= config.hole_min_area_frac * valid.size
    assert want_speckles.any() and want_holes.any()  # the cases under test occur
    assert np.array_equal(speckles(valid, config), want_speckles)
    assert np.array_equal(large_holes(valid, config), want_holes)


@pytest.mark.parametrize("min_cells", [1, 5, 30, 10_000])
def test_segmentation_box_holds_the_large_clusters_with_the_margin(min_cells: int) -> None:
    rng = np.random.default_rng(min_cells)
    candidate = ndimage.binary_dilation(rng.random((120, 200)) < 0.004, iterations=2)
    config = DepthConfig()
    box = _segmentation_box(candidate, min_cells, config)
    large = _component_sizes(candidate) >= min_cells
    if not large.any():
        assert box is None
        return
    reach = config.smooth_window_px + 2 * config.crease_step_px + 2
    pad = reach + config.smooth_window_px + config.crease_step_px
    rows, cols = np.flatnonzero(large.any(axis=1)), np.flatnonzero(large.any(axis=0))
    want = (
        slice(max(0, rows[0] - pad), min(candidate.shape[0], rows[-1] + 1 + pad)),
        slice(max(0, cols[0] - pad), min(candidate.shape[1], cols[-1] + 1 + pad)),
    )
    assert box == want


def _side_ramp_case(object_top: bool):
    from fallguard.frame import CameraIntrinsics

    rows, cols = 30, 60
    depth = np.full((rows, cols), 2.0, np.float32)
    heights = np.zeros((rows, cols), np.float32)
    if object_top:
        heights[10:20, -6:] = 0.05  # a thing cut by the image's right side: a flat top
    else:
        heights[:, -8:] = np.linspace(0.005, 0.04, 8, dtype=np.float32)  # the bend
    valid = np.ones((rows, cols), dtype=bool)
    candidate = heights > 0.004
    k = CameraIntrinsics(100.0, 100.0, 30.0, 15.0, cols, rows)
    cfg = DepthConfig(hole_band_m=0.5, noise_sigma0_m=0.001, noise_sigma2_per_m=0.0024)
    normal = np.array([0.0, -1.0, 0.0])
    return candidate, valid, depth, heights, k, normal, cfg


def test_stereo_bend_at_the_image_side_is_found_without_a_band() -> None:
    from fallguard.depth.clean import hole_ramp_cells

    # No no-depth band in view (a frame cut inside it): the image side is the hole.
    candidate, valid, depth, heights, k, normal, cfg = _side_ramp_case(object_top=False)
    ramp = hole_ramp_cells(candidate, valid, depth, heights, k, normal, 0.5, cfg)
    assert np.array_equal(ramp, candidate)
    # A flat top at the side is a thing, not a bend: only its outer column goes.
    candidate, valid, depth, heights, k, normal, cfg = _side_ramp_case(object_top=True)
    ramp = hole_ramp_cells(candidate, valid, depth, heights, k, normal, 0.5, cfg)
    assert ramp[:, -1].sum() == 10 and not ramp[:, :-1].any()
