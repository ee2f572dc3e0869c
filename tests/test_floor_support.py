"""Which support plane is the floor (the lowest large one, a camera-height prior, a pose),
what the rules do with a plane that is not the floor, and the depth-scale check."""

from __future__ import annotations

import math

import numpy as np
import pytest

from depth_scenes import box, render
from fallguard.depth.config import DepthConfig
from fallguard.depth.floor import fit_floor
from fallguard.depth.scale import depth_scale_problem, likely_scale_m
from fallguard.fusion.fuse import FusedObject
from fallguard.rules.config import RulesConfig
from fallguard.rules.judge import RuleContext, judge
from fallguard.vocab.hazard import Severity

CAMERA_HEIGHT_M = 1.2
TABLE_HEIGHT_M = 0.7
# A 1.2 x 2 m tabletop seen from 0.5 m above, 35 deg down: it fills 82 % of the view, the
# floor shows beyond its far edge (12 %).
TABLE = box((0.9, 0.0), (1.2, 2.0, TABLE_HEIGHT_M))


def _table_frame(floor: bool = True, pose: bool = False):
    frame, ids = render([TABLE], CAMERA_HEIGHT_M, 35.0, floor=floor)
    if not pose:
        frame.T_world_camera = None
    return frame, ids


def test_the_constructed_table_is_larger_than_the_floor_in_view():
    # The frame tests below are about a table that the largest-plane rule takes for floor.
    _, ids = _table_frame()
    assert np.count_nonzero(ids == 1) > 2 * np.count_nonzero(ids == 0) > 0


def test_lowest_large_plane_is_the_floor_under_a_table():
    frame, _ = _table_frame()
    floor = fit_floor(frame)
    assert floor.found, floor.reason
    assert abs(floor.offset_camera_m - CAMERA_HEIGHT_M) < 0.005
    assert "lowest of 2 parallel levels" in floor.reason


def test_without_a_lower_plane_the_table_stays_the_support_plane():
    # mOSD: floor cropped away, the table is the support plane when nothing says otherwise.
    frame, _ = _table_frame(floor=False)
    floor = fit_floor(frame)
    assert floor.found, floor.reason
    assert abs(floor.offset_camera_m - (CAMERA_HEIGHT_M - TABLE_HEIGHT_M)) < 0.005
    assert not floor.support_not_floor


@pytest.mark.parametrize(
    ("prior_m", "found"),
    [(CAMERA_HEIGHT_M, False), (1.1, False), (0.7, True), (0.5, True), (0.25, True)],
)
def test_camera_height_prior_rejects_a_table(prior_m, found):
    frame, _ = _table_frame(floor=False)
    floor = fit_floor(frame, camera_height_prior_m=prior_m)
    # 0.5 m below the camera: within prior_height_tolerance_m (0.3) of the prior, a floor.
    assert floor.found == found, floor.reason
    assert floor.support_not_floor == (not found)
    if not found:
        assert floor.reason == (
            f"a plane 0.50 m below the camera, the floor is expected {prior_m:.2f} m below "
            "(camera-height prior): a table; no floor in view"
        )
        assert abs(floor.support_below_camera_m - 0.5) < 0.005
        assert math.isnan(floor.offset_camera_m)


def test_prior_below_the_plane_says_lower_than_the_floor():
    frame, _ = _table_frame(floor=False)
    floor = fit_floor(frame, camera_height_prior_m=0.1)
    assert not floor.found and floor.support_not_floor
    assert "lower than the floor; no floor in view" in floor.reason


def test_the_prior_accepts_the_floor_under_the_table():
    frame, _ = _table_frame()
    floor = fit_floor(frame, camera_height_prior_m=1.1)
    assert floor.found, floor.reason
    assert abs(floor.offset_camera_m - CAMERA_HEIGHT_M) < 0.005


def test_pose_rejects_a_table_as_not_the_floor():
    frame, _ = _table_frame(floor=False, pose=True)
    floor = fit_floor(frame)
    assert not floor.found and floor.support_not_floor
    assert floor.reason == (
        "no plane matching the pose (walls and ceilings are not floor); a plane 0.50 m below "
        "the camera, the floor is expected 1.20 m below (pose): a table; no floor in view"
    )


def _cup(bottom_m: float) -> FusedObject:
    return FusedObject(
        id=1,
        sources=("rgb",),
        label="cup",
        category="bottle/cup",
        score=0.7,
        label_rule="test",
        box_px=(100.0, 200.0, 140.0, 260.0),
        position_camera_m=np.array([0.0, 0.3, 0.8]),
        position_world_m=None,
        bottom_height_m=bottom_m,
        top_height_m=float("nan"),
        size_m=None,
    )


@pytest.mark.parametrize(
    ("support_not_floor", "bottom_m", "severity", "rule"),
    [
        (True, float("nan"), Severity.NONE, "height"),  # on the table that is not the floor
        # no floor at all: maybe on a table, so at most [severity] height_unknown
        (False, float("nan"), Severity.MODERATE, "category"),
        (True, 0.0, Severity.HIGH, "category"),  # a known height decides
    ],
)
def test_objects_on_a_plane_that_is_not_the_floor(support_not_floor, bottom_m, severity, rule):
    ctx = RuleContext(has_floor=False, support_not_floor=support_not_floor, image_height_px=480)
    sev, reason, got_rule = judge(_cup(bottom_m), RulesConfig(), ctx)
    assert (sev, got_rule) == (severity, rule), reason
    if rule == "height":
        assert "not the floor" in reason


@pytest.mark.parametrize(
    ("true_scale_m", "given_scale_m", "likely"),
    [
        (0.0002, 0.001, 0.0002),  # TUM PNG read as millimetres
        (0.001, 0.0001, 0.001),  # millimetres read as 0.1 mm
        (0.001, 1.0, 0.001),  # millimetres taken for float metres
        (0.001, 0.001, None),  # right
        (0.0002, 0.0002, None),
    ],
)
def test_depth_scale_check_names_the_likely_scale(true_scale_m, given_scale_m, likely):
    rng = np.random.default_rng(0)
    depth_true_m = rng.uniform(1.0, 4.0, size=(480, 640)).astype(np.float32)
    depth_true_m[:, :100] = np.nan  # a band without depth
    depth_m = depth_true_m * np.float32(given_scale_m / true_scale_m)
    problem = depth_scale_problem(depth_m, given_scale_m, DepthConfig())
    if likely is None:
        assert problem is None
        return
    assert problem is not None
    assert "84% of the pixels hold depth" in problem
    assert f"--depth-scale {likely:g}" in problem


def test_depth_scale_check_without_a_known_scale_and_with_too_little_depth():
    depth_m = np.full((480, 640), 12.0, np.float32)
    problem = depth_scale_problem(depth_m, None, DepthConfig())
    assert problem is not None and "median 12.00 m is outside the sensor range" in problem
    assert "not known" in problem
    depth_m[:] = np.nan
    depth_m[:40, :40] = 12.0  # 25 samples on the stride-8 grid: too few to judge
    assert depth_scale_problem(depth_m, 0.001, DepthConfig()) is None


@pytest.mark.parametrize(
    ("value_m", "given", "low", "high", "scale"),
    [
        (0.22, 0.0002, 0.8, 1.4, 0.001),
        (12.0, 0.001, 0.3, 5.0, 0.0002),
        (500.0, 0.001, 0.3, 5.0, None),
    ],
)
def test_likely_scale(value_m, given, low, high, scale):
    assert likely_scale_m(value_m, given, low, high) == scale
