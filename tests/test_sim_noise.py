"""Simulator noise model: axial statistics, quantization, dropouts, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from fallguard.geometry import head_camera_pose
from fallguard.sim import Box, NoiseModel, Plane, Scene, paper_scene, render, wall_scene
from fallguard.sim.textures import Solid

ONLY_AXIAL = dict(
    shadows=False, edge_dropout=False, dark_dropout=False, grazing_dropout=False, color_noise=False
)


@pytest.mark.parametrize("distance_m", [1.0, 3.0])
def test_axial_noise_std_matches_the_model(distance_m):
    model = NoiseModel(**ONLY_AXIAL)
    frame, _ = render(wall_scene(distance_m), noise=model, seed=3)
    err = frame.depth_m.astype(np.float64) - distance_m
    assert np.isfinite(err).all()
    expected = float(model.axial_sigma_m(distance_m))
    # Nguyen et al. 2012: 1.9 mm at 1 m, 14 mm at 3 m.
    assert expected == pytest.approx(0.0012 + 0.0019 * (distance_m - 0.4) ** 2)
    assert np.std(err) == pytest.approx(expected, rel=0.2)
    assert abs(np.mean(err)) < 0.2 * expected


@pytest.mark.parametrize("distance_m", [1.0, 3.0])
def test_quantization_puts_depth_on_the_disparity_lattice(distance_m):
    model = NoiseModel(axial=False, **ONLY_AXIAL)
    frame, _ = render(wall_scene(distance_m), noise=model, seed=0)
    fb = model.sensor_focal_px * model.baseline_m
    disparity = fb / frame.depth_m.astype(np.float64)
    np.testing.assert_allclose(disparity * 8, np.round(disparity * 8), atol=1e-3)
    step = float(model.quantization_step_m(distance_m))
    assert np.max(np.abs(frame.depth_m - distance_m)) <= step / 2 + 1e-5
    assert step == pytest.approx(distance_m**2 / (8 * 580 * 0.075))


def _box_before_wall(**box_kw):
    box = Box(name="box", center_m=(1.75, 0.0, 1.0), size_xyz_m=(0.5, 0.4, 0.4), **box_kw)
    wall = wall_scene(2.5).objects[0]
    return Scene([wall, box], head_camera_pose(1.0, 0.0))


def test_projector_shadow_is_a_band_left_of_a_foreground_object():
    model = NoiseModel(axial=False, quantization=False, edge_dropout=False, color_noise=False)
    frame, truth = render(_box_before_wall(), noise=model)
    row = frame.depth_m[240]
    box_cols = np.flatnonzero(truth.instance_id[240] == 2)
    left, right = box_cols[0], box_cols[-1]
    shadow = np.flatnonzero(np.isnan(row))
    # Width f b (1/z_front - 1/z_wall) = 525 * 0.075 * (1/1.5 - 1/2.5) = 10.5 px.
    assert shadow.min() >= left - 12 and shadow.max() < left
    assert 10 <= len(shadow) <= 11
    assert np.isfinite(row[right:]).all() and np.isfinite(row[box_cols]).all()
    off = render(_box_before_wall(), noise=NoiseModel(shadows=False, edge_dropout=False))[0]
    assert np.isfinite(off.depth_m).all()


def test_dark_surfaces_and_range_limits_lose_depth():
    model = NoiseModel(**{**ONLY_AXIAL, "dark_dropout": True})
    frame, truth = render(_box_before_wall(texture=Solid((0.02, 0.02, 0.02))), noise=model)
    box = truth.instance_id == 2
    assert box.sum() > 1000
    assert np.isnan(frame.depth_m[box]).all() and np.isfinite(frame.depth_m[~box]).all()
    assert truth.instances[1].valid_depth_px == 0
    assert np.isnan(render(wall_scene(5.0), noise=model)[0].depth_m).all()
    assert np.isnan(render(wall_scene(0.4), noise=model)[0].depth_m).all()
    no_limits = NoiseModel(**{**ONLY_AXIAL, "range_limits": False})
    assert np.isfinite(render(wall_scene(5.0), noise=no_limits)[0].depth_m).all()


def test_edge_dropout_only_touches_depth_discontinuities():
    model = NoiseModel(axial=False, quantization=False, shadows=False, color_noise=False)
    _exact, truth = render(_box_before_wall(), noise=None)
    frame, _ = render(_box_before_wall(), noise=model, seed=1)
    lost = np.isnan(frame.depth_m)
    ids = truth.instance_id
    boundary = np.zeros_like(lost)
    boundary[:, 1:] |= ids[:, 1:] != ids[:, :-1]
    boundary[:, :-1] |= ids[:, 1:] != ids[:, :-1]
    boundary[1:] |= ids[1:] != ids[:-1]
    boundary[:-1] |= ids[1:] != ids[:-1]
    assert lost.any() and not (lost & ~boundary).any()
    assert 0.3 < lost[boundary].mean() < 0.7  # dropout probability 0.5


def test_grazing_incidence_loses_depth():
    scene = Scene([Plane()], head_camera_pose(0.3, 2.0))
    model = NoiseModel(**{**ONLY_AXIAL, "grazing_dropout": True, "range_limits": False})
    frame, _ = render(scene, noise=model)
    exact, _ = render(scene, noise=None)
    # Rows whose floor hit is seen more than 85 degrees off its normal come out empty.
    K = frame.intrinsics
    R = scene.T_world_camera[:3, :3]
    for v in (250, 300, 470):
        d = R @ np.array([0.0, (v - K.cy_px) / K.fy_px, 1.0])
        cos_inc = abs(d[2]) / np.linalg.norm(d)
        valid = np.isfinite(frame.depth_m[v]).mean()
        assert np.isfinite(exact.depth_m[v]).all()
        assert valid == (1.0 if cos_inc > np.cos(np.radians(85)) + 1e-3 else 0.0)


def test_noise_is_deterministic_for_a_seed():
    scene = paper_scene()
    a, _ = render(scene, seed=7)
    b, _ = render(scene, seed=7)
    c, _ = render(scene, seed=8)
    np.testing.assert_array_equal(a.depth_m, b.depth_m)
    np.testing.assert_array_equal(a.color, b.color)
    both = np.isfinite(a.depth_m) & np.isfinite(c.depth_m)
    assert np.mean(a.depth_m[both] != c.depth_m[both]) > 0.3
    assert not np.array_equal(a.color, c.color)
