"""Simulator scenes: the paper scene's contents, random clutter, empty floor, wall; CLI."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from fallguard.cli import main as cli_main
from fallguard.geometry import camera_height_and_pitch
from fallguard.sim import (
    CATEGORIES,
    NoiseModel,
    empty_floor_scene,
    paper_scene,
    random_scene,
    render,
    wall_scene,
)

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def noisy_paper():
    return render(paper_scene(), noise=NoiseModel(), seed=0)


def _horizontal_distance_m(truth, inst):
    return float(np.hypot(*(inst.centroid_world_m[:2] - truth.T_world_camera[:2, 3])))


def test_paper_scene_has_two_cats_a_thin_book_and_an_adapter_with_a_cord(noisy_paper):
    _frame, truth = noisy_paper
    names = sorted(i.name for i in truth.objects())
    assert names == ["book", "cat", "cat", "power adapter", "power cord"]
    big, small = sorted(truth.by_name("cat"), key=lambda c: -c.size_m.prod())
    np.testing.assert_allclose(big.size_m, [0.45, 0.25, 0.30])
    assert np.all(small.size_m < big.size_m)
    for cat in (big, small):
        assert cat.category == "animal" and cat.texture.startswith("skimage:chelsea")
        assert cat.visible_px > 3000  # enough for a color detector (about 90 x 55 px or more)
        assert cat.valid_depth_px > 0.85 * cat.visible_px  # and for the depth path
        assert 1.0 <= _horizontal_distance_m(truth, cat) <= 3.0
    (book,) = truth.by_name("book")
    assert book.category == "book/paper" and book.size_m[2] == pytest.approx(0.02)
    assert book.top_height_m == pytest.approx(0.02)
    assert book.visible_px > 2000
    (adapter,) = truth.by_name("power adapter")
    assert adapter.category == "cable/electronics"
    assert 0.04 <= adapter.top_height_m <= 0.06 and adapter.visible_px > 200
    (cord,) = truth.by_name("power cord")
    assert cord.primitive == "Tube" and cord.group == "power adapter" and cord.visible_px > 50
    for inst in (big, small, book, adapter, cord):
        assert 1.0 <= _horizontal_distance_m(truth, inst) <= 3.0
    # The objects do not overlap each other in the image (each is seen whole).
    boxes = [i.bbox_px for i in (big, small, book, adapter)]
    for a, b in itertools.combinations(boxes, 2):
        assert a[2] <= b[0] or b[2] <= a[0] or a[3] <= b[1] or b[3] <= a[1]
    # Camera as on a TIAGo head, and the floor plane agrees with it.
    height, pitch = camera_height_and_pitch(truth.floor_normal_camera, truth.floor_offset_camera_m)
    assert height == pytest.approx(1.1) and pitch == pytest.approx(40.0)


def test_paper_scene_furniture_stands_against_the_walls(noisy_paper):
    _, truth = noisy_paper
    walls = [i for i in truth.instances if i.kind == "wall"]
    furniture = [i for i in truth.instances if i.kind == "furniture"]
    assert {f.name for f in furniture} >= {"sofa", "cabinet"}
    for f in furniture:
        gaps = []
        for w in walls:
            # Horizontal gap between the two footprints (world bounding boxes).
            d = np.maximum(
                w.aabb_min_world_m - f.aabb_max_world_m, f.aabb_min_world_m - w.aabb_max_world_m
            )
            gaps.append(float(np.max(d[:2])))
        assert min(gaps) <= 0.01, f.name
    assert sum(f.visible_px for f in furniture) > 20000


def test_paper_scene_overrides():
    scene = paper_scene(camera_height_m=1.0, camera_pitch_deg=55, exclude=("book",))
    assert not scene.object_named("book")
    assert scene.T_world_camera[2, 3] == pytest.approx(1.0)
    with pytest.raises(TypeError, match="unknown overrides"):
        paper_scene(camera_heigth_m=1.0)


def test_empty_floor_and_wall_scenes():
    frame, truth = render(empty_floor_scene(), noise=None)
    assert truth.objects() == [] and {i.kind for i in truth.instances} == {"floor", "wall"}
    assert truth.floor_plane().found and truth.floor_plane().inlier_ratio > 0.9
    frame, truth = render(wall_scene(1.5), noise=None)
    assert truth.floor_normal_camera is None and not truth.floor_plane().found
    assert (truth.instance_id == 1).all()
    np.testing.assert_allclose(frame.depth_m, 1.5, atol=1e-6)


def test_random_scenes_are_seeded_and_varied():
    a, b = random_scene(5, n_objects=10), random_scene(5, n_objects=10)
    assert [o.name for o in a.objects] == [o.name for o in b.objects]
    np.testing.assert_array_equal(a.T_world_camera, b.T_world_camera)
    np.testing.assert_array_equal(render(a, seed=1)[0].depth_m, render(b, seed=1)[0].depth_m)
    kinds, names = set(), set()
    for seed in range(12):
        scene = random_scene(seed, n_objects=10)
        kinds |= {type(o).__name__ for o in scene.objects if o.kind == "object"}
        names |= {o.name for o in scene.objects if o.kind == "object"}
    assert kinds >= {"Box", "Cylinder", "Sphere", "Slab", "Tube", "PhotoObject"}
    assert {"cat", "book", "cable"} <= names


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_scene_geometry(seed):
    scene = random_scene(seed, n_objects=10)
    _frame, truth = render(scene, noise=None)
    height, pitch = camera_height_and_pitch(truth.floor_normal_camera, truth.floor_offset_camera_m)
    assert 1.0 <= height <= 1.2 and 30.0 <= pitch <= 60.0
    objs = [i for i in truth.instances if i.kind == "object"]
    assert len(objs) >= 6
    for inst in objs:
        assert inst.category in CATEGORIES
        assert 0.7 - 0.35 <= _horizontal_distance_m(truth, inst) <= 3.5 + 0.35
        assert inst.aabb_min_world_m[2] >= -1e-9  # nothing sinks into the floor
        assert inst.visible_px > 0
    assert any(i.top_height_m >= 0.03 and min(i.size_m[:2]) >= 0.05 for i in objs)
    # No interpenetration: vertical rays cast down over each pair's common footprint box
    # never hit both objects (everything stands on the floor, so a shared column would
    # mean the two solids overlap).
    prims = [o for o in scene.objects if o.kind == "object"]
    for p, q in itertools.combinations(prims, 2):
        lo = np.maximum(p.bounds_world()[0], q.bounds_world()[0])
        hi = np.minimum(p.bounds_world()[1], q.bounds_world()[1])
        if np.any(lo[:2] >= hi[:2]):
            continue
        gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 40), np.linspace(lo[1], hi[1], 40))
        origins = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, 2.0)], axis=1)
        down = np.broadcast_to([0.0, 0.0, -1.0], origins.shape)
        both = (p.intersect(origins, down) < np.inf) & (q.intersect(origins, down) < np.inf)
        assert not both.any(), (p.name, q.name)


def test_cli_sim_writes_the_frame_folder_and_demo_prints_the_table(tmp_path, capsys):
    assert cli_main(["sim", "paper_scene", "--out", str(tmp_path / "p"), "--no-noise"]) == 0
    files = sorted(p.name for p in (tmp_path / "p").iterdir())
    assert files == [
        "camera.json",
        "paper_scene_color.png",
        "paper_scene_depth.png",
        "paper_scene_gt.json",
        "paper_scene_label.png",
        "paper_scene_pose.json",
    ]
    cam = json.loads((tmp_path / "p" / "camera.json").read_text())
    assert {k: cam[k] for k in ("fx", "fy", "cx", "cy", "width", "height", "depth_scale")} == {
        "fx": 525.0,
        "fy": 525.0,
        "cx": 319.5,
        "cy": 239.5,
        "width": 640,
        "height": 480,
        "depth_scale": 0.001,
    }
    assert (
        cli_main(["sim", "random", "--out", str(tmp_path / "r"), "--n-frames", "2", "--seed", "4"])
        == 0
    )
    assert sorted(p.name for p in (tmp_path / "r").glob("*_color.png")) == [
        "random_4_color.png",
        "random_5_color.png",
    ]
    capsys.readouterr()
    assert cli_main(["demo", "--out", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert out.count("\ncat ") == 2 and "\nbook " in out and "\npower adapter " in out
    assert (tmp_path / "d" / "paper_scene_gt.json").is_file()
    assert cli_main(["sim", "wall", "--n-frames", "0", "--out", str(tmp_path)]) == 2
    capsys.readouterr()
    assert cli_main(["sim", "wall", "--time", "--n-frames", "2", "--no-noise"]) == 0
    timing = json.loads(capsys.readouterr().out)
    assert timing["scene"] == "wall" and timing["n_frames"] == 2 and timing["median_ms"] > 0


def test_random_scenes_work_without_the_darknet_photos(monkeypatch, tmp_path):
    from fallguard.sim import textures

    monkeypatch.setattr(textures, "DARKNET_DATA_DIR", tmp_path / "absent")
    assert [name for name, _ in textures.animal_photos()] == ["cat", "cat"]
    names = set()
    for seed in range(8):
        names |= {o.name for o in random_scene(seed, n_objects=10).objects}
    assert "cat" in names and not names & {"dog", "horse"}


def test_sim_cli_reports_an_unwritable_output_folder(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert cli_main(["sim", "wall", "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert "cannot create the output folder" in err and len(err.strip().splitlines()) == 1
