"""Simulator: exact ray hits, ground truth against the render's own depth, file round trip."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from fallguard.geometry import backproject, head_camera_pose, transform_points
from fallguard.io.folder import FrameFolderSource
from fallguard.sim import (
    Box,
    Cylinder,
    Ellipsoid,
    GroundTruth,
    Plane,
    Scene,
    Sphere,
    Tube,
    paper_scene,
    read_ground_truth,
    render,
    write_frame,
)


def _level_scene(objects, height_m=1.0):
    """Camera at (0, 0, height) looking horizontally along +x (no floor unless given)."""
    return Scene(list(objects), head_camera_pose(height_m, 0.0), name="test")


def _world_points(frame, truth, iid):
    pts_c = backproject(frame.depth_m, frame.intrinsics)[truth.instance_id == iid]
    return transform_points(frame.T_world_camera, pts_c.astype(np.float64))


def test_floor_depth_is_the_analytic_ray_plane_distance():
    height, pitch = 1.1, 40.0
    scene = Scene([Plane()], head_camera_pose(height, pitch))
    frame, truth = render(scene, noise=None)
    K = frame.intrinsics
    R = frame.T_world_camera[:3, :3]
    for u, v in [(0, 479), (319.5, 239.5), (639, 300), (100, 50)]:
        d = R @ np.array([(u - K.cx_px) / K.fx_px, (v - K.cy_px) / K.fy_px, 1.0])
        expected = -height / d[2]  # the ray parameter is the depth (optical z = 1)
        if float(u).is_integer() and float(v).is_integer():
            assert frame.depth_m[int(v), int(u)] == pytest.approx(expected, abs=1e-5)
    # The centre ray: optical axis pitched 40 deg down from 1.1 m.
    assert frame.depth_m[239:241, 319:321].mean() == pytest.approx(
        height / np.sin(np.radians(pitch)), abs=2e-3
    )
    assert truth.floor_offset_camera_m == pytest.approx(height)
    pts = backproject(frame.depth_m, K).reshape(-1, 3)
    residual = pts @ truth.floor_normal_camera + truth.floor_offset_camera_m
    assert np.nanmax(np.abs(residual)) < 1e-5


def test_sphere_box_cylinder_ellipsoid_hit_their_analytic_surfaces():
    sphere = Sphere(name="ball", center_m=(2.0, 0.6, 1.0), radius_m=0.25)
    box = Box(name="box", center_m=(2.5, -0.5, 1.0), size_xyz_m=(0.4, 0.3, 0.2))
    cyl = Cylinder(name="can", p0_m=(3.0, 0.0, 0.7), p1_m=(3.0, 0.0, 1.3), radius_m=0.1)
    ell = Ellipsoid(name="egg", center_m=(2.2, 0.0, 0.55), radii_m=(0.2, 0.3, 0.1), yaw_deg=30)
    frame, truth = render(_level_scene([sphere, box, cyl, ell]), noise=None)
    K = frame.intrinsics
    # Centre pixel of the sphere (it sits on the optical axis's row 0.6 m to the left).
    u = K.cx_px + K.fx_px * (-0.6) / 2.0
    assert np.isfinite(frame.depth_m[int(K.cy_px), round(u)])
    ids = {i.name: i.id for i in truth.instances}
    p = _world_points(frame, truth, ids["ball"])
    assert len(p) > 500
    np.testing.assert_allclose(np.linalg.norm(p - sphere.center_m, axis=1), 0.25, atol=1e-4)
    # Box: every hit lies on the box's surface (on its -x face or its +y side face).
    p = _world_points(frame, truth, ids["box"])
    assert len(p) > 500
    rel = np.abs(p - np.array(box.center_m)) / (np.array(box.size_xyz_m) / 2)
    np.testing.assert_allclose(rel.max(axis=1), 1.0, atol=1e-3)
    on_front = np.abs(p[:, 0] - 2.3) < 1e-4
    on_side = np.abs(p[:, 1] + 0.35) < 1e-4
    assert np.all(on_front | on_side) and on_front.sum() > 400 and on_side.sum() > 20
    # Cylinder side: distance to the vertical axis is the radius.
    p = _world_points(frame, truth, ids["can"])
    assert len(p) > 300
    np.testing.assert_allclose(np.hypot(p[:, 0] - 3.0, p[:, 1]), 0.1, atol=1e-4)
    # Ellipsoid: points satisfy the implicit equation in its own frame.
    p = _world_points(frame, truth, ids["egg"])
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    rel = p - ell.center_m
    local = np.stack([c * rel[:, 0] + s * rel[:, 1], -s * rel[:, 0] + c * rel[:, 1], rel[:, 2]], 1)
    np.testing.assert_allclose(((local / ell.radii_m) ** 2).sum(axis=1), 1.0, atol=2e-3)


def test_box_front_face_depth_is_exact_on_the_optical_axis():
    box = Box(name="box", center_m=(2.0, 0.0, 1.0), size_xyz_m=(0.5, 0.6, 0.6))
    frame, _ = render(_level_scene([box]), noise=None)
    assert frame.depth_m[240, 320] == pytest.approx(1.75, abs=1e-6)
    sphere = Sphere(name="ball", center_m=(2.0, 0.0, 1.0), radius_m=0.3)
    frame, _ = render(_level_scene([sphere]), noise=None)
    # Pixel (320, 240) is half a pixel off the axis: depth of the sphere there.
    x = (320 - 319.5) / 525 * 1.7
    assert frame.depth_m[240, 320] == pytest.approx(2.0 - np.sqrt(0.09 - 2 * x * x), abs=1e-4)
    cyl = Cylinder.upright("can", 2.0, 0.0, 0.2, 2.0)
    frame, _ = render(_level_scene([cyl]), noise=None)
    assert frame.depth_m[240, 320] == pytest.approx(1.8, abs=1e-4)


def test_tube_hits_lie_one_radius_from_the_polyline():
    pts = ((1.5, 0.3, 0.01), (1.8, 0.0, 0.01), (2.1, 0.2, 0.01), (2.4, -0.2, 0.01))
    tube = Tube(name="cable", points_m=pts, radius_m=0.01)
    scene = Scene([Plane(), tube], head_camera_pose(1.0, 45.0))
    frame, truth = render(scene, noise=None)
    p = _world_points(frame, truth, truth.by_name("cable")[0].id)
    assert len(p) > 200
    poly = np.asarray(pts)
    dist = np.full(len(p), np.inf)
    for a, b in itertools.pairwise(poly):
        s = np.clip(((p - a) @ (b - a)) / ((b - a) @ (b - a)), 0, 1)
        dist = np.minimum(dist, np.linalg.norm(p - (a + s[:, None] * (b - a)), axis=1))
    np.testing.assert_allclose(dist, 0.01, atol=2e-4)


@pytest.fixture(scope="module")
def exact_paper():
    return render(paper_scene(), noise=None)


def test_ground_truth_agrees_with_backprojection_of_its_own_depth(exact_paper):
    frame, truth = exact_paper
    pts_c = backproject(frame.depth_m, frame.intrinsics)
    R_wc, t_wc = frame.T_world_camera[:3, :3], frame.T_world_camera[:3, 3]
    checked = 0
    for inst in truth.instances:
        mask = truth.instance_id == inst.id
        assert int(mask.sum()) == inst.visible_px
        if inst.visible_px == 0:
            assert inst.bbox_px is None
            continue
        ys, xs = np.nonzero(mask)
        assert inst.bbox_px == (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
        p = pts_c[mask].astype(np.float64)
        assert np.linalg.norm(p.mean(axis=0) - inst.visible_centroid_camera_m) < 0.01
        if inst.centroid_world_m is None:
            continue
        # Every visible point lies inside the true shape's bounding box, whose size is the
        # extent; for symmetric shapes the centroid is the box's centre.
        pw = p @ R_wc.T + t_wc
        lo, hi = inst.aabb_min_world_m, inst.aabb_max_world_m
        np.testing.assert_allclose(hi - lo, inst.extent_world_m, atol=1e-9)
        assert np.all((pw >= lo - 1e-3) & (pw <= hi + 1e-3)), inst.name
        if inst.primitive != "Tube":
            np.testing.assert_allclose((lo + hi) / 2, inst.centroid_world_m, atol=1e-9)
        # Camera-frame centroid and extent are the world ones seen from the camera.
        np.testing.assert_allclose(
            transform_points(np.linalg.inv(frame.T_world_camera), inst.centroid_world_m),
            inst.centroid_camera_m,
            atol=1e-9,
        )
        checked += 1
    assert checked >= 8


def test_cats_boxes_agree_with_their_ellipsoids(exact_paper):
    frame, truth = exact_paper
    pts_w = transform_points(
        frame.T_world_camera, backproject(frame.depth_m, frame.intrinsics).astype(np.float64)
    )
    cats = truth.by_name("cat")
    assert len(cats) == 2
    for cat in cats:
        p = pts_w[truth.instance_id == cat.id]
        # Visible points of an ellipsoid standing on the floor: top height equals its top.
        assert p[:, 2].max() == pytest.approx(cat.top_height_m, abs=0.01)
        assert p[:, 2].max() == pytest.approx(cat.size_m[2], abs=0.01)


def test_round_trip_through_the_frame_folder_reader(tmp_path, exact_paper):
    frame, truth = exact_paper
    paths = write_frame(tmp_path, "paper_scene", frame, truth)
    assert {p.name for p in paths.values()} >= {
        "paper_scene_color.png",
        "paper_scene_depth.png",
        "camera.json",
        "paper_scene_pose.json",
        "paper_scene_gt.json",
        "paper_scene_label.png",
    }
    source = FrameFolderSource(tmp_path)
    assert len(source) == 1
    back = source[0]
    assert back.intrinsics.fx_px == 525.0 and back.intrinsics.width_px == 640
    np.testing.assert_array_equal(back.color, frame.color)
    both = np.isfinite(frame.depth_m)
    np.testing.assert_array_equal(np.isfinite(back.depth_m), both)
    assert np.max(np.abs(back.depth_m[both] - frame.depth_m[both])) <= 0.0005 + 1e-6
    np.testing.assert_allclose(back.T_world_camera, frame.T_world_camera, atol=1e-12)
    gt = read_ground_truth(paths["gt"])
    np.testing.assert_array_equal(gt.instance_id, truth.instance_id)
    assert [i.name for i in gt.instances] == [i.name for i in truth.instances]
    for a, b in zip(gt.instances, truth.instances, strict=True):
        assert a.bbox_px == b.bbox_px and a.visible_px == b.visible_px
        if b.centroid_world_m is not None:
            np.testing.assert_allclose(a.centroid_world_m, b.centroid_world_m)
    again = GroundTruth.from_json(truth.to_json(), truth.instance_id)
    np.testing.assert_allclose(again.floor_normal_camera, truth.floor_normal_camera)
    assert again.floor_plane().camera_height_m == pytest.approx(1.1)


def test_cli_output_read_back_agrees_with_its_ground_truth_within_1cm(tmp_path):
    """Issue 2's check end to end: `fallguard sim` + the PNG reader + the written truth."""
    from fallguard.cli import main as cli_main

    assert cli_main(["sim", "paper_scene", "--no-noise", "--out", str(tmp_path)]) == 0
    frame = FrameFolderSource(tmp_path)[0]
    truth = read_ground_truth(tmp_path / "paper_scene_gt.json")
    pts = backproject(frame.depth_m, frame.intrinsics)
    objects = truth.objects()
    assert len(objects) == 5
    for inst in objects:
        mask = truth.instance_id == inst.id
        ys, xs = np.nonzero(mask)
        assert inst.bbox_px == (xs.min(), ys.min(), xs.max() + 1, ys.max() + 1)
        mean = pts[mask].astype(np.float64).mean(axis=0)
        assert np.linalg.norm(mean - inst.visible_centroid_camera_m) < 0.01, inst.name


def test_bench_sim_reports_both_noise_settings(capsys):
    import json

    from fallguard.cli import main

    assert main(["bench", "sim", "--sim-frames", "1", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["benchmark"] == "sim"
    rows = {r["what"]: r for r in rep["results"]}
    assert set(rows) == {
        "render paper scene 640x480, noise on",
        "render paper scene 640x480, noise off",
    }
    for row in rows.values():
        assert row["n"] == 1 and 0 < row["min_ms"] <= row["median_ms"] <= row["max_ms"]
        assert row["target_ms"] == 250.0 and isinstance(row["meets_target"], bool)
