"""The person stage: real photos of people lying and standing on a real RGB-D frame."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fallguard.depth.obstacles import detect_obstacles
from fallguard.frame import CameraIntrinsics
from fallguard.models.sample_images import person_photo
from fallguard.person import (
    LYING,
    SITTING_ON_FLOOR,
    STANDING,
    UNKNOWN,
    PersonCandidate,
    PersonConfig,
    depth_candidates,
    find_people,
    is_person_sized,
    person_box_candidates,
)
from fallguard.person.find import HEAD, HIPS, SHOULDERS, posture_from_heights
from person_scenes import paste_person

# Whole-body photos are 1.7 m long; the astronaut's ends at her waist (0.9 m of body;
# standing, its bottom edge is 0.9 m above the floor).
PHOTOS = {
    "darknet-person": (1.7, 0.0),
    "kite-left": (1.7, 0.0),
    "kite-right": (1.7, 0.0),
    "astronaut": (0.9, 0.8),
}
DISTANCE_M = 2.4


@pytest.fixture(scope="module")
def living(shared_data):
    from fallguard.io.sources import open_source

    src = open_source(shared_data / "nyu_living")
    frame = src.load_record(next(r for r in src.records if r.depth_path is not None))
    floor, _ = detect_obstacles(frame)
    assert floor.found, floor.reason
    return frame, floor


def _photo(name: str) -> np.ndarray:
    photo = person_photo(name)
    if photo is None:
        pytest.skip(f"{name}: Debian's darknet photos are not installed")
    return photo.rgb


@pytest.mark.shared
@pytest.mark.parametrize("name", list(PHOTOS))
@pytest.mark.parametrize(("turns", "rotation_deg"), [(1, -90.0), (3, 90.0)])
def test_photo_lying_on_a_low_box_is_a_person_lying(living, name, turns, rotation_deg) -> None:
    frame, floor = living
    length_m = PHOTOS[name][0] if name != "astronaut" else 0.9
    pasted = paste_person(frame, floor, _photo(name), "lying", length_m, DISTANCE_M, turns)
    floor2, objects = detect_obstacles(pasted.frame)
    candidates = depth_candidates(objects)
    assert candidates, "the low box is not a person-sized depth object"
    found = find_people(pasted.frame, floor2, candidates)
    assert len(found) == 1
    person = found[0]
    assert person.posture == LYING and person.on_floor and person.certain
    assert person.placed_from == "depth" and "all <= 0.5 m" in person.reason
    assert person.score >= PersonConfig().min_person_score
    # The crop was turned to bring the head up: head left in the image is -90 degrees.
    assert person.rotation_deg == pytest.approx(rotation_deg, abs=15)
    torso = [*HEAD, *SHOULDERS, *HIPS]
    heights = person.heights_above_floor_m[torso]
    assert np.nanmax(heights) < 0.3  # the box top is 0.2 m above the floor
    # Keypoints lie on the pasted photo, in the frame's pixels.
    x0, y0, x1, y1 = pasted.box_px
    good = person.keypoint_scores >= PersonConfig().min_keypoint_score
    xy = person.keypoints_px[good]
    assert np.all((xy[:, 0] > x0 - 10) & (xy[:, 0] < x1 + 10))
    assert np.all((xy[:, 1] > y0 - 10) & (xy[:, 1] < y1 + 10))


@pytest.mark.shared
@pytest.mark.parametrize("name", list(PHOTOS))
def test_photo_standing_is_a_person_standing(living, name) -> None:
    frame, floor = living
    length_m, bottom_m = PHOTOS[name]
    if name == "astronaut":
        length_m = 0.8
    pasted = paste_person(
        frame, floor, _photo(name), "standing", length_m, DISTANCE_M, standing_bottom_m=bottom_m
    )
    floor2, objects = detect_obstacles(pasted.frame)
    # Standing, it is too tall to be a person lying: the pose model is not run on it.
    tall = [o for o in objects if o.top_height_m > 1.2]
    assert tall and not any(is_person_sized(o)[0] for o in tall)
    found = find_people(pasted.frame, floor2, [PersonCandidate(pasted.box_px, "rgb", 0)])
    assert len(found) == 1
    person = found[0]
    assert person.posture == STANDING and not person.on_floor and person.certain
    assert person.rotation_deg == pytest.approx(0.0)
    head = np.nanmedian(person.heights_above_floor_m[list(HEAD)])
    assert 1.2 < head < 1.8


@pytest.mark.shared
@pytest.mark.parametrize("name", ["darknet-person", "kite-left"])
def test_without_depth_the_floor_ray_places_a_standing_person(living, name) -> None:
    frame, floor = living
    pasted = paste_person(frame, floor, _photo(name), "standing", 1.7, DISTANCE_M)
    no_depth = dataclasses.replace(pasted.frame, depth_m=None)
    found = find_people(no_depth, floor, [PersonCandidate(pasted.box_px, "rgb", 0)])
    assert len(found) == 1
    person = found[0]
    assert person.placed_from == "floor ray" and not person.certain
    assert person.posture == STANDING and "less certain" in person.reason
    # Placed in one vertical plane facing the camera: the same horizontal distance.
    pts = person.keypoints_camera_m[np.isfinite(person.keypoints_camera_m[:, 0])]
    n = floor.normal_camera
    horizontal = pts - np.outer(pts @ n, n)
    facing = horizontal.mean(axis=0) / np.linalg.norm(horizontal.mean(axis=0))
    ahead_m = horizontal @ facing
    assert np.ptp(ahead_m) < 0.01
    assert 2.0 < ahead_m.mean() < 3.5  # the photo is 2.4 m ahead; ankles above its bottom edge
    assert 1.2 < np.nanmedian(person.heights_above_floor_m[list(HEAD)]) < 1.9


def _shared_frames(shared_data):
    from fallguard.io.sources import open_source

    pcl_cam = CameraIntrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
    for name, cam in (("nyu_living", None), ("pcl_floor", pcl_cam)):
        src = open_source(shared_data / name, camera=cam)
        for rec in src.records:
            if rec.depth_path is not None:
                yield src.load_record(rec)


@pytest.mark.shared
def test_real_things_are_never_people(shared_data) -> None:
    # Every object of 8 real frames (chairs, table, sofa, laptop, box, ...), not only the
    # person-sized ones, goes through the pose model: none is a person.
    tried = 0
    for frame in _shared_frames(shared_data):
        floor, objects = detect_obstacles(frame)
        cands = [
            PersonCandidate(tuple(map(float, o.box_px)), "depth", i, o.mask)
            for i, o in enumerate(objects)
            if o.n_points >= 200
        ]
        tried += len(cands)
        assert find_people(frame, floor, cands) == []
    assert tried > 100


def _heights(head: float, shoulders: float, hips: float) -> np.ndarray:
    h = np.full(17, np.nan)
    h[list(HEAD)], h[list(SHOULDERS)], h[list(HIPS)] = head, shoulders, hips
    return h


@pytest.mark.parametrize(
    ("head", "shoulders", "hips", "posture"),
    [
        (0.2, 0.15, 0.1, LYING),
        (0.45, 0.5, 0.3, LYING),
        (0.9, 0.7, 0.15, SITTING_ON_FLOOR),
        (1.6, 1.4, 0.9, STANDING),
        (1.2, 1.0, 0.5, STANDING),  # on a chair
        (math.nan, math.nan, 0.1, UNKNOWN),
        (0.9, math.nan, math.nan, UNKNOWN),
        (0.74, 0.64, math.nan, SITTING_ON_FLOOR),  # hips hidden by the knees
        (1.2, 1.0, math.nan, STANDING),  # on a chair, hips hidden
        (math.nan, 0.45, math.nan, UNKNOWN),  # shoulders alone
    ],
)
def test_posture_from_heights(head, shoulders, hips, posture) -> None:
    got, reason = posture_from_heights(_heights(head, shoulders, hips), PersonConfig())
    assert got == posture
    if posture != UNKNOWN:
        assert reason.endswith(")") and "above the floor" in reason


def test_person_box_candidates_keep_confident_person_boxes() -> None:
    from fallguard.models.types import Detection2D

    dets = [
        Detection2D((0.0, 0.0, 10.0, 30.0), 0, "person", 0.8),
        Detection2D((0.0, 0.0, 10.0, 30.0), 0, "person", 0.1),
        Detection2D((0.0, 0.0, 10.0, 30.0), 16, "dog", 0.9),
    ]
    got = person_box_candidates(dets)
    assert [(c.index, c.source) for c in got] == [(0, "rgb")]


@pytest.mark.parametrize(
    ("extent", "top", "ok"),
    [
        ((1.7, 0.5, 0.3), 0.3, True),
        ((0.5, 1.6, 0.3), 0.3, True),
        ((0.4, 0.3, 0.3), 0.3, False),  # too short
        ((1.7, 0.08, 0.05), 0.05, False),  # a cable or a rug's edge
        ((1.7, 0.5, 1.7), 1.7, False),  # standing: tall
        ((3.0, 1.0, 0.4), 0.4, False),  # a sofa or a bed
    ],
)
def test_is_person_sized(extent, top, ok) -> None:
    from fallguard.depth.types import DepthObject

    obj = DepthObject(
        np.zeros((4, 4), bool), (0, 0, 4, 4), np.zeros(3), None, np.array(extent), top, 0.0,
        extent[0] * extent[1], 100, np.zeros(3, np.uint8),
    )  # fmt: skip
    assert is_person_sized(obj)[0] is ok


@pytest.mark.parametrize(
    ("extent", "top", "why"),
    [
        ((1.7, 1.3, 0.3), 0.3, "width"),  # a rug or a bed's worth of floor
        ((2.0, 0.2, 0.3), 0.3, "longer than wide"),  # a board or a pole
        ((1.7, 0.5, 0.05), 0.05, "top"),  # flat: papers, a rug
    ],
)
def test_is_person_sized_says_why_not(extent, top, why) -> None:
    from fallguard.depth.types import DepthObject

    obj = DepthObject(
        np.zeros((4, 4), bool), (0, 0, 4, 4), np.zeros(3), None, np.array(extent), top, 0.0,
        extent[0] * extent[1], 100, np.zeros(3, np.uint8),
    )  # fmt: skip
    ok, reason = is_person_sized(obj)
    assert not ok and why in reason


# Synthetic footprints on a 1 cm per pixel floor: (x0, x1) columns of pieces 30 cm wide.
_SHAPE = (40, 600)


def _pieces(spans: list[tuple[int, int]]):
    from fallguard.depth.types import DepthObject
    from fallguard.person.find import _footprint

    feet, objects = {}, []
    for k, (x0, x1) in enumerate(spans):
        ys, xs = np.mgrid[5:35:4, x0:x1:4]
        px = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(np.float64)
        feet[k] = _footprint(px, px / 100.0, np.full(len(px), 0.2))
        mask = np.zeros(_SHAPE, bool)
        mask[5:35, x0:x1] = True
        objects.append(
            DepthObject(mask, (x0, 5, x1, 35), np.zeros(3), None, np.array([0.3, 0.3, 0.2]),
                        0.2, 0.0, 0.09, mask.sum(), np.zeros(3, np.uint8))
        )  # fmt: skip
    return feet, objects


@pytest.mark.parametrize(
    ("gap_cm", "no_depth_between", "joined"),
    [
        (10, False, True),  # nearly touching: one thing
        (30, False, False),  # floor seen between: two things
        (30, True, True),  # no depth between: dark clothes
        (70, True, False),  # farther than a thigh
    ],
)
def test_pieces_join_when_near_or_across_no_depth(gap_cm, no_depth_between, joined) -> None:
    from fallguard.person.find import _groups

    feet, objects = _pieces([(0, 60), (60 + gap_cm, 150 + gap_cm)])
    depth = np.ones(_SHAPE)
    if no_depth_between:
        depth[:, 60 : 60 + gap_cm] = np.nan
    groups = _groups(feet, objects, depth, PersonConfig())
    assert [g for g, _, _ in groups] == ([[0, 1]] if joined else [])
    if joined:
        length, width = groups[0][1:]
        assert length == pytest.approx((150 + gap_cm) / 100, abs=0.06)
        assert width == pytest.approx(0.3, abs=0.06)


def test_a_row_of_touching_pieces_does_not_chain_beyond_a_body() -> None:
    from fallguard.person.find import _groups

    # Four 0.8 m pieces 0.1 m apart: 3.5 m in all; a body is at most max_length_m.
    feet, objects = _pieces([(0, 80), (90, 170), (180, 260), (270, 350)])
    groups = _groups(feet, objects, np.ones(_SHAPE), PersonConfig())
    assert [g for g, _, _ in groups] == [[0, 1], [2, 3]]
    assert all(length <= PersonConfig().max_length_m for _, length, _ in groups)


@pytest.mark.parametrize(
    ("rise_m", "stands_up"),
    [
        (0.0, False),  # flat: a photo on a box, a rug
        (0.3, False),  # a body 0.3 m wide, its heights spread over 0.3 m: top half 0.12 m
        (0.5, True),  # top half 0.2 m > 0.56 x 0.3 m: a face standing up
    ],
)
def test_a_footprint_rising_like_a_face_stands_up(rise_m, stands_up) -> None:
    from fallguard.person.find import _stands_up

    feet, _ = _pieces([(0, 150)])  # 1.5 m x 0.3 m
    heights = np.linspace(0.0, rise_m, len(feet[0].heights_m))
    foot = dataclasses.replace(feet[0], heights_m=heights)
    assert _stands_up([foot], PersonConfig()) is stands_up


@pytest.mark.shared
def test_unrelated_low_things_are_not_one_body(shared_data) -> None:
    # pcl_floor: a laptop, a box, a stand, a castor and far pieces, all low; the laptop and
    # the box touch, but together they are not a body's size.
    from fallguard.io.sources import open_source

    cam = CameraIntrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
    frame = next(iter(open_source(shared_data / "pcl_floor", camera=cam).iter_frames()))
    floor, objects = detect_obstacles(frame)
    laptop = max(range(len(objects)), key=lambda i: objects[i].n_points)
    cands = depth_candidates(objects, frame, floor)
    assert len(objects) >= 6 and len(cands) <= 2
    assert all(laptop not in c.members for c in cands)
    assert all(len(c.members) <= 2 for c in cands)


@pytest.mark.shared
@pytest.mark.parametrize("max_top_share", [0.56, 100.0])
def test_a_face_standing_up_is_not_a_candidate(shared_data, max_top_share) -> None:
    # pcl_floor: a cardboard box and the blue panel beside it are a body's size on the
    # floor (alone and together), but their points rise like a face (the top half of
    # their heights spans 0.63-0.68 of their width) where a body lying seen from above
    # spans at most half (the lying body of the next test is still a candidate).
    from fallguard.io.sources import open_source

    cam = CameraIntrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
    frame = next(iter(open_source(shared_data / "pcl_floor", camera=cam).iter_frames()))
    floor, objects = detect_obstacles(frame)
    cands = depth_candidates(objects, frame, floor, PersonConfig(max_top_share=max_top_share))
    assert [len(c.members) for c in cands] == ([] if max_top_share < 1 else [2, 1])


def test_a_lying_body_with_dark_trousers_is_one_candidate() -> None:
    from fallguard.boxes import box_overlap_min
    from fallguard.sim import NoiseModel, person_scene, render

    # The trousers give no depth: torso and shins are apart by the thighs' length.
    frame, truth = render(person_scene("lying", 2.0, yaw_deg=0.0), noise=NoiseModel(), seed=1)
    floor, objects = detect_obstacles(frame)
    body = next(i for i in truth.instances if i.category == "person").bbox_px
    cands = depth_candidates(objects, frame, floor)
    best = min(cands, key=lambda c: c.body_deviation)
    assert len(best.members) >= 3
    # The whole body (1.6 x 0.35 m), not the torso alone (0.9 x 0.3 m: deviation 0.9).
    assert box_overlap_min(best.box_px, body) >= 0.9 and best.body_deviation < 0.3
    # Objects left out (ruled out by their place) neither join a group nor are tried.
    kept = [i for i in range(len(objects)) if i not in best.members[1:]]
    without = depth_candidates(objects, frame, floor, only=kept)
    assert all(set(c.members) <= set(kept) for c in without)
    assert best.members not in [c.members for c in without]
    assert depth_candidates(objects, frame, floor, only=[]) == []


class _CountingPose:
    """A pose model that scores every crop ``score`` (one for all 17 keypoints, or one
    each) and records the crops' shapes."""

    input_size_px = 192

    def __init__(self, score: float | list[float]) -> None:
        self.score = np.broadcast_to(np.asarray(score, np.float64), (17,))
        self.crops: list[tuple[int, ...]] = []

    def estimate(self, crop):
        from fallguard.models.pose import Pose2D

        self.crops.append(crop.shape[:2])
        return Pose2D(np.full((17, 2), 5.0), self.score.copy())


def _no_floor():
    from fallguard.depth.types import FloorPlane

    return FloorPlane(False, np.array([0.0, -1.0, 0.0]), 1.0, reason="test")


def _frame_without_depth():
    from fallguard.frame import Frame

    cam = CameraIntrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
    return Frame(np.zeros((480, 640, 3), np.uint8), None, cam)


def _squat_candidates() -> list[PersonCandidate]:
    # Squat boxes (4 rotations each) of distinct heights; deviations out of list order.
    return [
        PersonCandidate((0.0, 0.0, 100.0, 100.0 + 10 * k), "depth", k, None, (k,), dev)
        for k, dev in enumerate([0.9, 0.1, 0.5])
    ]


def test_the_pose_model_runs_a_bounded_number_of_times_most_body_like_first() -> None:
    pose = _CountingPose(0.1)  # nothing is a person: every rotation is tried
    cfg = PersonConfig(max_pose_runs_per_frame=6, pair_rotations=False)
    assert find_people(_frame_without_depth(), _no_floor(), _squat_candidates(), pose, cfg) == []
    tall = [max(shape) for shape in pose.crops]
    assert len(tall) == 6
    # All four rotations of the most body-like (110 px, +10 % margin each side), then two
    # of the next (120 px); the least body-like (100 px) is not tried.
    assert tall[:4] == [132] * 4 and tall[4:] == [144] * 2


def test_opposite_rotations_of_a_long_candidate_share_one_run() -> None:
    # Long boxes (2 rotations each: 60 px wide, 200, 220, 240 px long), deviations out of
    # list order; squat ones keep one run per rotation (the test above).
    cands = [
        PersonCandidate((0.0, 0.0, 60.0, 200.0 + 20 * k), "depth", k, None, (k,), dev)
        for k, dev in enumerate([0.9, 0.1, 0.5])
    ]
    pose = _CountingPose(0.1)  # under pair_min_score: no rotation is run alone
    cfg = PersonConfig(max_pose_runs_per_frame=2)
    assert find_people(_frame_without_depth(), _no_floor(), cands, pose, cfg) == []
    # One square per candidate, both crops side by side, as tall as the crop (+10 % each
    # side): the most body-like (220 px long), then the next (240); not the least.
    assert pose.crops == [(264, 264), (288, 288)]


@pytest.mark.parametrize(
    ("score", "runs", "found"),
    [
        (0.10, 1, False),  # under pair_min_score (0.15): neither way a person
        (0.20, 2, False),  # unsure: the chosen rotation again alone, still under 0.3
        # Unsure (mean 0.19), but only 4 keypoints confident: a thing, not run again ...
        ([0.5] * 4 + [0.1] * 13, 1, False),
        # ... with the 6 of pair_rerun_min_keypoints (mean 0.19): a body, run again alone.
        ([0.35] * 6 + [0.1] * 11, 2, False),
        (0.35, 1, True),  # a person from the pair alone
    ],
)
def test_an_unsure_pair_is_run_again_alone(score, runs, found) -> None:
    long = PersonCandidate((0.0, 0.0, 60.0, 200.0), "depth", 0, None, (0,), 0.1)
    pose = _CountingPose(score)
    people = find_people(_frame_without_depth(), _no_floor(), [long], pose)
    assert len(pose.crops) == runs and bool(people) is found
    # The pair is one square as tall as the crop (240 px: 200 + 10 % each side), the
    # rotation alone the crop (72 x 240 px).
    assert pose.crops[0] == (240, 240) and pose.crops[1:] == [(240, 72)] * (runs - 1)


def test_a_piece_of_a_body_clearly_found_is_not_tried_alone() -> None:
    group = PersonCandidate((0.0, 0.0, 60.0, 200.0), "depth", 1, None, (1, 2), 0.1)
    piece = PersonCandidate((0.0, 0.0, 60.0, 120.0), "depth", 1, None, (1,), 0.5)
    other = PersonCandidate((300.0, 0.0, 360.0, 150.0), "depth", 3, None, (3,), 0.7)
    pose = _CountingPose(0.5)  # every crop a person, above the early-accept score
    found = find_people(_frame_without_depth(), _no_floor(), [piece, other, group], pose)
    assert [f.candidate for f in found] == [other, group]
    assert len(pose.crops) == 2  # one rotation each (early accept), none for the piece
