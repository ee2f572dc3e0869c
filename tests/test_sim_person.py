"""The simulator's articulated person: ground truth, and what the person stage makes of it."""

from __future__ import annotations

import numpy as np
import pytest

from fallguard.depth.obstacles import detect_obstacles
from fallguard.person import LYING, STANDING, PersonCandidate, depth_candidates, find_people
from fallguard.sim import Body, person_scene, render


@pytest.mark.parametrize(
    ("posture", "top_m"), [("standing", 1.7), ("sitting", 0.95), ("lying", 0.29)]
)
def test_body_rests_on_the_floor_at_its_posture_height(posture, top_m) -> None:
    body = Body(posture=posture, x_m=2.0, y_m=0.0, height_m=1.7)
    lo, hi = body.bounds_world()
    assert 0.0 <= lo[2] < 0.015  # on the floor, not in it
    assert hi[2] == pytest.approx(top_m, abs=0.02)
    length = max(hi[:2] - lo[:2])
    assert length > (0.9 if posture == "sitting" else 0.5)
    if posture == "lying":  # head towards +y of the body frame (yaw 0: world +y)
        j = body.joints_world()
        assert j["head"][1] > j["pelvis"][1] > j["r_ankle"][1]


@pytest.mark.parametrize("posture", ["standing", "sitting", "lying"])
def test_ground_truth_is_a_person_with_its_posture(posture) -> None:
    frame, truth = render(person_scene(posture, 1.5, camera_pitch_deg=25.0), seed=0)
    people = [i for i in truth.instances if i.category == "person"]
    assert len(people) == 1
    p = people[0]
    assert p.name == "person" and p.posture == posture and p.primitive == "Body"
    assert p.texture.startswith("person photo:")
    assert p.visible_px > 5000 and p.bbox_px is not None
    assert p.to_dict()["posture"] == posture
    assert type(p).from_dict(p.to_dict()).posture == posture
    # The photo is on the body: its pixels are not the background grey.
    x0, y0, x1, y1 = p.bbox_px
    mask = truth.instance_id[y0:y1, x0:x1] == p.id
    assert frame.color[y0:y1, x0:x1][mask].std() > 20


def test_lying_bodies_near_the_robot_are_found_lying() -> None:
    # 1.0 and 1.5 m ahead, across the view both ways and at 40 degrees: 5 of the 6 are found
    # (measured; farther away the pose model's score falls below the person threshold,
    # see the person stage's notes), none in another posture, none uncertain.
    found_lying = 0
    for distance_m in (1.0, 1.5):
        for yaw_deg in (0.0, 180.0, 40.0):
            frame, _ = render(person_scene("lying", distance_m, yaw_deg=yaw_deg), seed=1)
            floor, objects = detect_obstacles(frame)
            found = find_people(frame, floor, depth_candidates(objects, frame, floor))
            assert len(found) <= 1
            for f in found:
                assert f.posture == LYING and f.certain
                assert np.nanmax(f.heights_above_floor_m) < 0.5
                found_lying += 1
    assert found_lying >= 5


@pytest.mark.parametrize("distance_m", [1.5, 2.5])
def test_standing_body_is_not_on_the_floor(distance_m) -> None:
    frame, truth = render(person_scene("standing", distance_m, camera_pitch_deg=20.0), seed=1)
    floor, objects = detect_obstacles(frame)
    # Not a person-sized low object: the pose model is not run on its depth.
    assert find_people(frame, floor, depth_candidates(objects, frame, floor)) == []
    # Boxed by a detector: standing.
    box = next(i for i in truth.instances if i.category == "person").bbox_px
    found = find_people(frame, floor, [PersonCandidate(tuple(map(float, box)), "rgb", 0)])
    assert [f.posture for f in found] == [STANDING]


def test_bench_person_reports_with_and_without_a_person(capsys) -> None:
    import json

    from fallguard.cli import main

    assert main(["bench", "person", "--repeats", "1", "--warmup", "0", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["benchmark"] == "person" and rep["target_ms"] == 15.0
    assert list(rep["found"].values()) == [[], [LYING]]
    rows = rep["results"]
    assert len(rows) == 3 and all(r["n"] == 1 for r in rows)
    assert rows[0]["what"].endswith("(1 person-like candidate(s), 0 found)")
    assert rows[1]["what"].endswith("(2 person-like candidate(s), 1 found)")
