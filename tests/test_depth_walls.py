"""The vertical-surface search: known walls found, the same surfaces as the plain
reference search (tests/walls_reference.py) on constructed, simulated and real frames,
reproducible, and its exact shortcuts (percentiles, block scoring) equal numpy's."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from depth_scenes import box, render
from fallguard.depth.config import DepthConfig
from fallguard.depth.types import FloorPlane
from fallguard.depth.walls import (
    VerticalSurface,
    WallConfig,
    _inlier_counts,
    _percentiles,
    find_vertical_surfaces,
)
from fallguard.frame import Frame
from walls_reference import reference_vertical_surfaces

CAMERA_HEIGHT_M = 1.0
PITCH_DEG = 10.0  # the walls are seen whole, foot to top


def _floor(frame: Frame) -> FloorPlane:
    """The exact z = 0 floor of a constructed frame, in its camera frame."""
    assert frame.T_world_camera is not None
    up_camera = frame.T_world_camera[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    return FloorPlane(True, up_camera, float(frame.T_world_camera[2, 3]))


def _to_camera(frame: Frame, points_world_m: np.ndarray) -> np.ndarray:
    assert frame.T_world_camera is not None
    R, t = frame.T_world_camera[:3, :3], frame.T_world_camera[:3, 3]
    camera: np.ndarray = (np.asarray(points_world_m) - t) @ R
    return camera


def _search(frame: Frame, cfg: WallConfig | None = None) -> list[VerticalSurface]:
    assert frame.depth_m is not None
    return find_vertical_surfaces(frame.depth_m, frame.intrinsics, _floor(frame), cfg)


def _assert_same(got: list[VerticalSurface], want: list[VerticalSurface]) -> None:
    """The same surfaces, every field the same float (tolerance 0)."""
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=True):
        for name in (f.name for f in dataclasses.fields(VerticalSurface)):
            assert np.array_equal(getattr(g, name), getattr(w, name)), name


def _reference(frame: Frame, floor: FloorPlane, cfg: WallConfig | None = None):
    assert frame.depth_m is not None
    return reference_vertical_surfaces(
        frame.depth_m, frame.intrinsics, floor, cfg or WallConfig(), DepthConfig()
    )


def _scene(kind: str) -> Frame:
    """Constructed rooms (world metres, camera at the origin looking along +x)."""
    walls = {
        # A wall facing the camera at x = 3 m, 1.5 m tall.
        "front": [box((3.05, 0.0), (0.1, 4.0, 1.5))],
        # The same and a side wall along y = 1.2 m from x = 1.5 to 3 m.
        "corner": [box((3.05, 0.0), (0.1, 4.0, 1.5)), box((2.25, 1.25), (1.5, 0.1, 1.5))],
        # A cabinet front 0.8 m wide, 0.9 m tall at x = 2.5 m.
        "cabinet": [box((2.7, -0.3), (0.4, 0.8, 0.9))],
        # Not walls: a low box, a slab held 0.4 m up (a table's apron), a 0.15 m column.
        "low": [box((2.0, 0.0), (0.6, 1.0, 0.3))],
        "raised": [box((2.5, 0.0), (0.6, 1.0, 0.5), z0=0.4)],
        "column": [box((2.3, 0.0), (0.15, 0.15, 1.6))],
    }[kind]
    frame, _ = render(walls, height_m=CAMERA_HEIGHT_M, pitch_deg=PITCH_DEG)
    return frame


@pytest.mark.parametrize(
    ("kind", "foot_world_m", "along_world", "min_length_m", "max_top_m"),
    [
        ("front", [3.0, 0.0, 0.0], [0.0, 1.0, 0.0], 2.5, 1.5),
        ("cabinet", [2.5, -0.3, 0.0], [0.0, 1.0, 0.0], 0.7, 0.9),
    ],
)
def test_a_known_wall_is_found_where_it_is(
    kind: str, foot_world_m, along_world, min_length_m: float, max_top_m: float
) -> None:
    frame = _scene(kind)
    (wall,) = _search(frame)
    # The wall's foot point is on the found plane, within 1 cm; its direction within 1 deg.
    foot_camera = _to_camera(frame, np.array([foot_world_m]))
    assert abs(float(wall.distance_m(foot_camera)[0])) < 0.01
    along_camera = frame.T_world_camera[:3, :3].T @ np.array(along_world)
    assert abs(float(along_camera @ wall.direction_camera)) > np.cos(np.radians(1.0))
    assert wall.length_m >= min_length_m
    assert wall.bottom_height_m < 0.1
    assert max_top_m - 0.25 < wall.top_height_m <= max_top_m + 0.01
    # Its normal points at the camera's side: the camera is at +distance.
    assert float(wall.distance_m(np.zeros((1, 3)))[0]) > 0
    assert wall.residual_m < 0.01


@pytest.mark.parametrize(
    ("width_m", "found"),
    [(4.0, True), (0.5, False)],  # a wall's foot; a box's front
)
def test_a_wall_foot_along_the_top_edge_is_a_surface_cut_by_the_view(
    width_m: float, found: bool
) -> None:
    # Pitched 40 deg down from 1 m (TIAGo-like), the view's top edge meets a wall 3 m
    # ahead 0.17 m above the floor: only its foot is in view, under min_height_m.
    frame, _ = render([box((3.05, 0.0), (0.1, width_m, 1.5))], height_m=1.0, pitch_deg=40.0)
    walls = _search(frame)
    if not found:  # narrower than cut_min_length_m: could be a thing on the floor
        assert walls == []
        return
    (wall,) = walls
    assert wall.cut_by_view
    assert 0.05 <= wall.top_height_m - wall.bottom_height_m < WallConfig().min_height_m
    assert wall.length_m > 2.0
    foot_camera = _to_camera(frame, np.array([[3.0, 0.0, 0.0]]))
    assert abs(float(wall.distance_m(foot_camera)[0])) < 0.01
    # The same strip is no surface when the view goes on above it.
    assert _search(frame, WallConfig(top_edge_px=-1.0)) == []
    _assert_same(walls, _reference(frame, _floor(frame)))


def test_a_corner_gives_both_walls_longest_first() -> None:
    frame = _scene("corner")
    walls = _search(frame)
    assert len(walls) == 2
    front, side = walls
    assert front.length_m > side.length_m > 1.0
    assert abs(float(front.distance_m(_to_camera(frame, np.array([[3.0, 0.5, 0.0]])))[0])) < 0.01
    assert abs(float(side.distance_m(_to_camera(frame, np.array([[2.0, 1.2, 0.0]])))[0])) < 0.01


@pytest.mark.parametrize("kind", ["low", "raised", "column"])
def test_no_wall_on_low_raised_or_thin_things(kind: str) -> None:
    assert _search(_scene(kind)) == []


@pytest.mark.parametrize("kind", ["front", "corner", "cabinet", "low", "raised", "column"])
@pytest.mark.parametrize("seed", [0, 7])
def test_constructed_scenes_equal_the_reference(kind: str, seed: int) -> None:
    frame = _scene(kind)
    cfg = WallConfig(seed=seed)
    _assert_same(_search(frame, cfg), _reference(frame, _floor(frame), cfg))


def test_reproducible_and_the_seed_matters_only_within_noise() -> None:
    frame = _scene("corner")
    first, again = _search(frame), _search(frame)
    _assert_same(first, again)
    other = _search(frame, WallConfig(seed=3))
    assert len(other) == len(first)
    for a, b in zip(first, other, strict=True):
        assert abs(a.length_m - b.length_m) < 0.1
        assert abs(float(a.normal_camera @ b.normal_camera)) > np.cos(np.radians(1.0))


def _moving_paper_scene(i: int) -> Frame:
    from fallguard.bench._sequence import _moving
    from fallguard.sim import NoiseModel, paper_scene
    from fallguard.sim import render as render_scene

    frame, _ = render_scene(_moving(paper_scene(), i), noise=NoiseModel(), seed=i)
    return frame


def _floor_of(frame: Frame) -> FloorPlane:
    from fallguard.depth.obstacles import detect_obstacles

    floor, _ = detect_obstacles(frame)
    return floor


@pytest.mark.parametrize("i", [0, 20, 44])
def test_simulated_paper_scene_frames_equal_the_reference(i: int) -> None:
    """Frames of the bench's moving-camera paper scene, with the true floor of the render:
    the sofa's front along the image's top edge in each (a surface cut by the view), and
    in frames 20 and 44 the cabinet's front or both cabinets' too."""
    frame = _moving_paper_scene(i)
    floor = _floor(frame)
    assert frame.depth_m is not None
    got = find_vertical_surfaces(frame.depth_m, frame.intrinsics, floor)
    _assert_same(got, _reference(frame, floor))
    assert len(got) == {0: 1, 20: 2, 44: 3}[i]
    assert all(w.cut_by_view for w in got)  # the cabinets run off the view too
    assert got[0].top_height_m - got[0].bottom_height_m < WallConfig().min_height_m


@pytest.mark.shared
def test_real_annotated_frames_equal_the_reference(shared_data) -> None:
    """Every annotated real frame (the frames of ``fallguard eval real``)."""
    from fallguard.eval.real_floor import default_folders, read_annotations
    from fallguard.io.sources import open_source

    n_frames = n_walls = 0
    for folder in default_folders(shared_data):
        ann = read_annotations(folder)
        src = open_source(folder, camera=ann.intrinsics, depth_scale_m=ann.depth_scale_m)
        records = {r.frame_id: r for r in src.records}
        for frame_id in ann.frames:
            frame = src.load_record(records[frame_id])
            floor = _floor_of(frame)
            assert frame.depth_m is not None
            got = find_vertical_surfaces(frame.depth_m, frame.intrinsics, floor)
            _assert_same(got, _reference(frame, floor))
            n_frames, n_walls = n_frames + 1, n_walls + len(got)
    assert n_frames >= 14 and n_walls > 0


@pytest.mark.parametrize("q", [(2.0, 98.0), (0.0, 100.0), (50.0, 25.0), (49.99, 99.5)])
def test_percentiles_are_numpys(q: tuple[float, float]) -> None:
    """Every size up to 400 (n = 26, 76, ...: a fraction of exactly 0.5 at 2 %)."""
    rng = np.random.default_rng(5)
    for n in range(1, 401):
        values = rng.normal(0.5, 0.3, n)
        assert _percentiles(values, q) == [float(v) for v in np.percentile(values, list(q))]


@pytest.mark.parametrize(("k", "m"), [(1, 60), (31, 200), (32, 200), (33, 200), (128, 1000)])
def test_block_scoring_equals_one_pass(k: int, m: int) -> None:
    rng = np.random.default_rng(k + m)
    angle = rng.uniform(0, np.pi, k)
    nx, ny, c = np.cos(angle), np.sin(angle), rng.normal(0, 1, k)
    pxy, tol = rng.normal(0, 1, (m, 2)), rng.uniform(0.01, 0.2, m)
    # Points exactly at their tolerance of the first line (x = 0, dyadic): inliers.
    nx[0], ny[0], c[0] = 1.0, 0.0, 0.0
    pxy[:20, 0] = tol[:20] = np.arange(1, 21) / 64
    dist = np.abs(nx[:, None] * pxy[:, 0] + ny[:, None] * pxy[:, 1] - c[:, None])
    one_pass = (dist <= tol).sum(1)
    got = _inlier_counts(nx, ny, c, pxy, tol)
    assert got.tolist() == one_pass.tolist()
    assert one_pass.max() > 0


@pytest.mark.parametrize(("kind", "lines_scored"), [("low", 0), ("column", 0), ("front", 1)])
def test_the_search_stops_when_no_surface_can_be_left(
    kind: str, lines_scored: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A low box alone (under 0.5 m of height span) or a column alone (its points' extent
    under 0.4 m) holds enough points for a search but no surface: no hypothesis is
    scored. A single wall: one search, then too few points are left."""
    import fallguard.depth.walls as walls

    calls = []

    def counting(*args):
        calls.append(len(args[0]))
        return _inlier_counts(*args)

    monkeypatch.setattr(walls, "_inlier_counts", counting)
    _search(_scene(kind))
    assert len(calls) == lines_scored
