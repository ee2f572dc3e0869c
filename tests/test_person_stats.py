"""The person stage's lean statistics equal numpy's bit for bit (the stage's outputs rest on it)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from fallguard.person._stats import covariance_2, medians, percentiles


def _samples(n: int, seed: int, dtype: type = np.float64) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.normal(1.5, 0.7, size=n).astype(dtype)


@pytest.mark.parametrize("n", [1, 2, 3, 7, 20, 101, 1319, 4000])
@pytest.mark.parametrize("q", [[99.0, 1.0], [50.0, 90.0], [0.0, 100.0], [25.0], [33.3, 66.6, 99.9]])
def test_percentiles_equal_numpy_bitwise(n: int, q: list[float]) -> None:
    for seed in range(3):
        x = _samples(n, seed)
        ours = percentiles(x, q)
        ref = np.percentile(x, q)
        assert ours.dtype == ref.dtype == np.float64
        assert ours.tobytes() == ref.tobytes()


@pytest.mark.parametrize("n", [1, 5, 600])
def test_percentiles_of_rows_equal_numpy_along_axis_0(n: int) -> None:
    """Rows of a (2, N) array against numpy's percentile of the (N, 2) transpose (as the
    principal extents were taken)."""
    rows = np.stack([_samples(n, 1), _samples(n, 2)])
    ours = percentiles(rows, [99.0, 1.0])
    ref = np.percentile(rows.T, [99.0, 1.0], axis=0)  # (Q, 2)
    assert ours.T.tobytes() == ref.tobytes()


def test_percentiles_of_float32_and_ties() -> None:
    x = np.array([0.3, 0.3, 0.3, 1.0, 1.0, 2.5], np.float32)
    for q in ([10.0, 50.0, 90.0], [1.0, 99.0]):
        ref = np.percentile(x, q)
        ours = percentiles(x, q)
        assert ours.dtype == ref.dtype
        assert ours.tobytes() == ref.tobytes()
    # Does not modify its input.
    assert x.tolist() == pytest.approx([0.3, 0.3, 0.3, 1.0, 1.0, 2.5])


@pytest.mark.parametrize("n", [2, 3, 50, 1319, 5000])
def test_covariance_equals_numpy_cov_bitwise(n: int) -> None:
    rng = np.random.default_rng(n)
    pts = rng.normal(size=(n, 2)) * [0.8, 0.2] + [1.0, -3.0]
    for points in (pts - pts.mean(axis=0), pts):
        ours = covariance_2(points)
        ref = np.cov(points.T)
        assert ours.shape == (2, 2)
        assert ours.tobytes() == ref.tobytes()


def test_medians_equal_numpy_median_of_the_valid_entries() -> None:
    rng = np.random.default_rng(5)
    for dtype in (np.float32, np.float64):
        values = rng.uniform(0.5, 4.0, size=(40, 25)).astype(dtype)
        valid = rng.random((40, 25)) < rng.random((40, 1))  # from none to all per row
        valid[0] = False
        valid[1] = True
        ours = medians(values, valid)
        assert ours.dtype == dtype
        for row, ok, m in zip(values, valid, ours, strict=True):
            if ok.any():
                ref = np.median(row[ok])
                assert np.asarray(m).tobytes() == np.asarray(ref, dtype).tobytes()
            else:
                assert np.isnan(m)
    empty = medians(np.zeros((0, 9), np.float32), np.zeros((0, 9), bool))
    assert empty.shape == (0,)


@pytest.mark.parametrize("n", [1, 2, 9, 4096, 8193])
def test_mean_rows_equals_numpy_mean_bitwise(n: int) -> None:
    from fallguard.person._stats import mean_rows

    rng = np.random.default_rng(n)
    for _ in range(5):
        pts = rng.normal(size=(n, 2)) * rng.uniform(0.01, 50.0) + rng.uniform(-5.0, 5.0)
        assert mean_rows(pts).tobytes() == pts.mean(axis=0).tobytes()


# The person stage's computations as they were before they were made lean: the references
# the stage's candidates, crops and keypoints must not move from.


def _principal_reference(pts: np.ndarray) -> tuple[Any, ...]:
    center = pts.mean(axis=0)
    d = pts - center
    _, evecs = np.linalg.eigh(np.cov(d.T) + 1e-12 * np.eye(2))
    major, minor = evecs[:, 1], evecs[:, 0]
    along = np.stack([d @ major, d @ minor], axis=1)
    length, width = np.subtract(*np.percentile(along, [99.0, 1.0], axis=0))
    return center, major, minor, float(length), float(width)


def _depth_at_reference(
    depth_m: np.ndarray, u: float, v: float, r: int, mask: np.ndarray | None
) -> float:
    import math

    h, w = depth_m.shape
    ui, vi = round(u), round(v)
    x0, x1, y0, y1 = max(0, ui - r), min(w, ui + r + 1), max(0, vi - r), min(h, vi + r + 1)
    if x0 >= x1 or y0 >= y1:
        return math.nan
    win = depth_m[y0:y1, x0:x1]
    ok = np.isfinite(win) & (win > 0)
    if mask is not None:
        ok &= mask[y0:y1, x0:x1]
    return float(np.median(win[ok])) if ok.any() else math.nan


def _footprint_reference(pixels: np.ndarray, floor_m: np.ndarray) -> tuple[np.ndarray, ...]:
    cells = np.floor(floor_m / 0.02).astype(np.int64)
    cells -= cells.min(axis=0)
    keys = cells[:, 0] * (int(cells[:, 1].max()) + 1) + cells[:, 1]
    _, first = np.unique(keys, return_index=True)
    cell_m = floor_m[first]
    return pixels[first], cell_m, cell_m.min(axis=0), cell_m.max(axis=0)


def _gap_reference(a: Any, b: Any, reach_m: float) -> tuple[float, int, int]:
    import math

    from scipy.spatial import cKDTree

    if np.any(a.lo_m - reach_m > b.hi_m) or np.any(b.lo_m - reach_m > a.hi_m):
        return math.inf, -1, -1
    na = np.flatnonzero(
        np.all((a.floor_m >= b.lo_m - reach_m) & (a.floor_m <= b.hi_m + reach_m), 1)
    )
    nb = np.flatnonzero(
        np.all((b.floor_m >= a.lo_m - reach_m) & (b.floor_m <= a.hi_m + reach_m), 1)
    )
    if not len(na) or not len(nb):
        return math.inf, -1, -1
    d, ka = cKDTree(a.floor_m[na]).query(b.floor_m[nb], k=1, distance_upper_bound=reach_m)
    k = int(np.argmin(d))
    if not np.isfinite(d[k]):
        return math.inf, -1, -1
    return float(d[k]), int(na[ka[k]]), int(nb[k])


def _floor_points_reference(mask: np.ndarray, frame: Any, floor: Any) -> tuple[Any, ...] | None:
    from fallguard.geometry import backproject_pixels, floor_basis

    ys, xs = np.nonzero(mask[::4, ::4])
    ys, xs = ys * 4, xs * 4
    z = frame.depth_m[ys, xs].astype(np.float64)
    ok = np.isfinite(z) & (z > 0)
    if ok.sum() < 20:
        return None
    p = backproject_pixels(xs[ok], ys[ok], z[ok], frame.intrinsics)
    e1, e2 = floor_basis(floor.normal_camera)
    px = np.stack([xs[ok], ys[ok]], axis=1).astype(np.float64)
    return px, np.stack([p @ e1, p @ e2], axis=1), p, floor.height_above_m(p)


def _same(a: Any, b: Any) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return bool(a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes())


@pytest.fixture(scope="module")
def lying_scene() -> tuple[Any, Any, Any]:
    """A simulated person lying 1.5 m ahead (`fallguard bench person`), its depth objects."""
    from fallguard.depth.obstacles import detect_obstacles
    from fallguard.sim import NoiseModel, person_scene, render

    frame = render(person_scene("lying", 1.5), noise=NoiseModel(), seed=1)[0]
    floor, objects = detect_obstacles(frame)
    return frame, floor, objects


def test_floor_points_footprints_and_gaps_equal_the_references(lying_scene: Any) -> None:
    from fallguard.person.find import _floor_points, _footprint, _footprint_gap

    frame, floor, objects = lying_scene
    feet = {}
    for i, o in enumerate(objects):
        ref = _floor_points_reference(o.mask, frame, floor)
        ours = _floor_points(o.mask, frame, floor, o.box_px)
        assert (ours is None) == (ref is None)
        if ref is None or ours is None:
            continue
        assert all(_same(x, y) for x, y in zip(ours, ref, strict=True))
        feet[i] = _footprint(ours[0], ours[1], ours[3])
        f = feet[i]
        assert all(
            _same(x, y)
            for x, y in zip((f.pixels, f.floor_m, f.lo_m, f.hi_m),
                            _footprint_reference(ours[0], ours[1]), strict=True)
        )  # fmt: skip
    assert len(feet) >= 4
    for i in feet:
        for j in feet:
            for reach in (0.05, 0.5):
                assert _footprint_gap(feet[i], feet[j], reach) == _gap_reference(
                    feet[i], feet[j], reach
                )


def test_floor_points_in_a_box_off_the_stride_grid_equal_the_whole_mask() -> None:
    """A box whose corner is not on the stride's grid (and one past the image's edges)
    scans the same pixels as the whole mask."""
    from fallguard.frame import CameraIntrinsics, Frame
    from fallguard.person.find import _floor_points

    cam = CameraIntrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.5, 3.0, (480, 640)).astype(np.float32)
    frame = Frame(np.zeros((480, 640, 3), np.uint8), depth, cam)
    floor = _a_floor()
    mask = np.zeros((480, 640), bool)
    mask[201:299, 33:157] = True
    for box in [(33, 201, 157, 299), (-7, -3, 700, 500), (30, 200, 160, 300)]:
        ours = _floor_points(mask, frame, floor, box)
        ref = _floor_points_reference(mask, frame, floor)
        assert ours is not None and ref is not None
        assert all(_same(x, y) for x, y in zip(ours, ref, strict=True))


def _a_floor() -> Any:
    from fallguard.depth.types import FloorPlane

    n = np.array([0.0, -0.9, -0.3])
    n /= np.linalg.norm(n)
    return FloorPlane(True, n, 1.0)


def test_principal_axes_equal_the_reference(lying_scene: Any) -> None:
    from fallguard.person.find import _floor_points, _principal

    frame, floor, objects = lying_scene
    sets = []
    for o in objects:
        found = _floor_points(o.mask, frame, floor, o.box_px)
        if found is not None:
            sets += [found[0], found[1]]
    sets.append(np.concatenate([s for s in sets if s.shape[1] == 2][:4]))
    rng = np.random.default_rng(0)
    sets += [rng.normal(size=(n, 2)) for n in (2, 3, 50, 3000)]
    for pts in sets:
        ours, ref = _principal(pts), _principal_reference(pts)
        assert all(_same(x, y) for x, y in zip(ours, ref, strict=True))


def test_keypoint_depths_equal_the_reference_loop(lying_scene: Any) -> None:
    """Windows inside, across the edges of and outside the image, with and without a mask,
    on the simulated frame's depth (holes included) and at half pixels (rounded to even)."""
    from fallguard.person.find import _depth_at

    frame, _, objects = lying_scene
    depth = frame.depth_m
    rng = np.random.default_rng(1)
    ys, xs = np.nonzero(objects[0].mask)
    pick = rng.choice(len(xs), 60, replace=False)
    xy = np.concatenate(
        [
            np.stack([xs[pick], ys[pick]], axis=1) + rng.uniform(-2.0, 2.0, (60, 2)),
            rng.uniform([-10, -10], [650, 490], (200, 2)),
            np.array([[0.5, 0.5], [1.5, 2.5], [639.5, 479.5], [-3.0, 100.0], [700.0, 50.0]]),
        ]
    )
    for r in (0, 1, 3):
        for mask in (None, objects[0].mask, np.logical_or.reduce([o.mask for o in objects])):
            ours = _depth_at(depth, xy, r, mask)
            ref = np.array([_depth_at_reference(depth, u, v, r, mask) for u, v in xy])
            assert ours.dtype == np.float64
            assert np.array_equal(ours, ref, equal_nan=True)
            assert np.isfinite(ours).sum() >= 30
