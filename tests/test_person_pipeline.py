"""The person stage in the pipeline: fusion of the findings, the rules, the output."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from fallguard.depth.obstacles import detect_obstacles
from fallguard.depth.types import DepthObject
from fallguard.eval.hazards import evaluate_people, map_from_truth
from fallguard.fusion.fuse import FusedObject, FusionConfig
from fallguard.fusion.people import attach_people
from fallguard.models.pose import KEYPOINT_NAMES
from fallguard.models.types import Detection2D
from fallguard.naming.name import NamedDepthObject
from fallguard.output.schema import evidence_from_json, evidence_to_json
from fallguard.person import LYING, SITTING_ON_FLOOR, STANDING, UNKNOWN, PersonCandidate
from fallguard.person.find import PersonFinding
from fallguard.pipeline import Pipeline, PipelineConfig
from fallguard.rgb.localize import LocalizedDetection
from fallguard.rules.config import RulesConfig
from fallguard.rules.judge import RuleContext, apply_rules, judge
from fallguard.sim import NoiseModel, person_scene, render
from fallguard.vocab.hazard import Severity


@pytest.fixture(scope="module")
def pipeline() -> Pipeline:
    return Pipeline()


def _finding(
    source: str, index: int, members=(), posture=LYING, score=0.5, box=(0.0, 0.0, 100.0, 40.0)
) -> PersonFinding:
    kp = np.zeros((17, 3))
    kp[:, 0] = np.linspace(-0.4, 0.4, 17)
    kp[:, 2] = 2.0
    return PersonFinding(
        candidate=PersonCandidate(box, source, index, None, tuple(members)),
        score=score,
        rotation_deg=-90.0,
        keypoints_px=np.full((17, 2), 10.0),
        keypoint_scores=np.full(17, 0.6),
        keypoints_camera_m=kp,
        heights_above_floor_m=np.full(17, 0.2),
        placed_from="depth",
        certain=True,
        posture=posture,
        reason="head 0.20 m above the floor",
    )


def _piece(i: int, box, centroid) -> DepthObject:
    x0, y0, x1, y1 = box
    mask = np.zeros((60, 120), bool)
    mask[y0:y1, x0:x1] = True
    return DepthObject(
        mask, box, np.array(centroid, float), None, np.array([0.5, 0.3, 0.2]), 0.2, 0.0,
        0.15, 400, np.zeros(3, np.uint8), id=i,
    )  # fmt: skip


def _fused(k: int, label: str, category: str, rgb=None, depth=(), box=(0.0, 0.0, 10.0, 10.0)):
    pos = depth[0].obj.centroid_camera_m if depth else np.array([0.0, 0.0, 2.0])
    return FusedObject(
        id=k, sources=(("rgb",) if rgb else ()) + (("depth",) if depth else ()), label=label,
        category=category, score=0.4, label_rule="", box_px=box, position_camera_m=pos,
        position_world_m=None, rgb=rgb, depth=list(depth),
    )  # fmt: skip


def _localized(det: Detection2D) -> LocalizedDetection:
    pos = np.array([0.0, 0.0, 2.0])
    return LocalizedDetection(det, pos, None, "segment", 100, False)


def test_a_depth_finding_makes_one_person_of_its_pieces_and_the_person_box() -> None:
    legs = _piece(0, (0, 10, 50, 40), (-0.3, 0.0, 2.0))
    torso = _piece(1, (50, 10, 100, 40), (0.3, 0.0, 2.0))
    far = _piece(2, (0, 45, 20, 60), (3.0, 0.0, 5.0))  # another thing, not near the body
    det = Detection2D((40.0, 0.0, 110.0, 45.0), 0, "person", 0.6)
    other = Detection2D((0.0, 0.0, 60.0, 45.0), 1, "suitcase", 0.5)
    fused = [
        _fused(1, "person", "person", _localized(det), box=det.box_px),
        _fused(2, "suitcase", "bag/container", _localized(other), [NamedDepthObject(legs)]),
        _fused(3, "unknown object", "other", None, [NamedDepthObject(torso)], torso.box_px),
        _fused(4, "unknown object", "other", None, [NamedDepthObject(far)], far.box_px),
    ]
    rgb_finding = _finding("rgb", 0, (0,), score=0.35, box=det.box_px)
    depth_finding = _finding("depth", 1, (0, 1), score=0.5)
    out = attach_people(fused, [rgb_finding, depth_finding], [legs, torso, far], [det, other])
    assert [o.id for o in out] == [1, 2]
    person, thing = out
    assert (person.label, person.category) == ("person", "person")
    assert set(person.sources) == {"rgb", "depth", "pose"}
    assert person.rgb.detection is det  # the person box, not the suitcase's
    assert [d.detection for d in person.duplicates] == [other]
    assert {d.obj.id for d in person.depth} == {0, 1}
    assert person.person is depth_finding  # the higher-scoring of the two findings
    assert person.box_px == (0.0, 0.0, 110.0, 45.0)
    assert thing.depth[0].obj is far and thing.person is None


def test_an_rgb_finding_attaches_to_its_detection_and_takes_its_body_pieces() -> None:
    det = Detection2D((0.0, 0.0, 100.0, 60.0), 0, "person", 0.7)
    leg = _piece(0, (10, 30, 30, 60), (0.35, 0.0, 2.0))  # near a keypoint, in the box
    ball = _piece(1, (60, 40, 80, 60), (0.0, 0.0, 3.0))  # in the box, 1 m behind the body
    fused = [
        _fused(1, "person", "person", _localized(det), box=det.box_px),
        _fused(2, "unknown object", "other", None, [NamedDepthObject(leg)], leg.box_px),
        _fused(3, "unknown object", "other", None, [NamedDepthObject(ball)], ball.box_px),
    ]
    finding = _finding("rgb", 0, (0,), posture=STANDING, box=det.box_px)
    out = attach_people(fused, [finding], [leg, ball], [det], FusionConfig())
    assert [o.id for o in out] == [1, 2]
    assert out[0].person is finding and out[0].rgb.detection is det
    assert [d.obj for d in out[0].depth] == [leg]
    assert out[1].depth[0].obj is ball and out[1].category == "other"


@pytest.mark.parametrize(
    ("posture", "kp_score", "centroid", "joins"),
    [
        (LYING, 0.6, (0.9, 0.0, 2.3), True),  # a leg beyond the body's box, 0.6 m off
        (SITTING_ON_FLOOR, 0.6, (0.9, 0.0, 2.3), True),
        (STANDING, 0.6, (0.9, 0.0, 2.3), False),  # not a hazard: a thing at its feet stays
        (LYING, 0.2, (0.9, 0.0, 2.3), False),  # the keypoint is not confident
        (LYING, 0.6, (0.9, 0.0, 3.4), False),  # under the keypoint, 1.5 m behind the body
    ],
)
def test_a_piece_under_a_keypoint_of_a_person_on_the_floor_joins_it(
    posture, kp_score, centroid, joins
) -> None:
    det = Detection2D((0.0, 0.0, 60.0, 40.0), 0, "person", 0.7)
    piece = _piece(0, (80, 10, 110, 30), centroid)  # no overlap with the person's box
    fused = [
        _fused(1, "person", "person", _localized(det), box=det.box_px),
        _fused(2, "unknown object", "other", None, [NamedDepthObject(piece)], piece.box_px),
    ]
    finding = _finding("rgb", 0, (), posture=posture, box=det.box_px)
    kp_px = finding.keypoints_px.copy()
    kp_px[15] = (95.0, 20.0)  # the left ankle, inside the piece's box
    scores = finding.keypoint_scores.copy()
    scores[15] = kp_score
    finding = replace(finding, keypoints_px=kp_px, keypoint_scores=scores)
    out = attach_people(fused, [finding], [piece], [det], FusionConfig())
    assert len(out) == (1 if joins else 2)
    assert [d.obj for d in out[0].depth] == ([piece] if joins else [])


def test_simulated_lying_persons_legs_beyond_the_crop_are_not_things(pipeline) -> None:
    # At 2.5 m, 40 degrees, the legs lie beyond the pose crop and their pieces outside the
    # person's box; the ankles' keypoints fall in them.
    frame, truth = render(person_scene("lying", 2.5, yaw_deg=40.0), noise=NoiseModel(), seed=0)
    pipeline.semantic_map = map_from_truth(truth)
    result = pipeline.process(frame)
    h = _one_person_hazard(result)
    assert h.severity is Severity.CRITICAL and h.evidence.person.posture == LYING
    assert [x.label for x in result.hazards] == ["person"]


def test_no_people_leaves_the_objects_unchanged() -> None:
    fused = [_fused(1, "cat", "animal")]
    assert attach_people(fused, [], [], []) is fused


def _ctx() -> RuleContext:
    return RuleContext(has_floor=True, image_height_px=480)


@pytest.mark.parametrize(
    ("posture", "severity", "words"),
    [
        (LYING, Severity.CRITICAL, "person lying on the floor"),
        (SITTING_ON_FLOOR, Severity.CRITICAL, "person sitting on the floor on the floor"),
        (STANDING, Severity.NONE, "person standing"),
    ],
)
def test_the_pose_posture_decides_a_persons_verdict(posture, severity, words) -> None:
    obj = _fused(1, "person", "person", box=(0.0, 0.0, 10.0, 40.0))  # tall box: not lying
    obj.top_height_m = 1.6
    obj.person = _finding("rgb", 0, posture=posture)
    sev, reason, rule = judge(obj, RulesConfig(), _ctx())
    assert (sev, rule) == (severity, "person")
    assert reason.startswith(words) and "head 0.20 m above the floor" in reason


def test_an_unknown_posture_falls_back_to_the_geometry() -> None:
    obj = _fused(1, "person", "person", box=(0.0, 20.0, 10.0, 60.0))  # top in view
    obj.top_height_m, obj.bottom_height_m = 1.6, 0.0
    obj.person = _finding("rgb", 0, posture=UNKNOWN)
    sev, reason, _ = judge(obj, RulesConfig(), _ctx())
    assert sev is Severity.NONE and reason.startswith("person not lying (top 1.60 m")


def test_a_low_person_found_by_the_pose_model_keeps_its_label() -> None:
    # Without the finding, depth support refutes a 0.25 m tall "person" box (min 0.4 m).
    det = Detection2D((0.0, 20.0, 100.0, 60.0), 0, "person", 0.6)
    piece = _piece(0, (0, 20, 100, 60), (0.0, 0.0, 2.0))
    obj = _fused(1, "person", "person", _localized(det), [NamedDepthObject(piece)], det.box_px)
    obj.top_height_m, obj.bottom_height_m = 0.25, 0.0
    refuted, _, _ = apply_rules([obj], RulesConfig(), _ctx())[:3]
    assert [h.label for h in refuted] == ["unknown object"]
    obj.person = _finding("rgb", 0)
    hazards, _, _ = apply_rules([obj], RulesConfig(), _ctx())
    assert [(h.label, h.severity) for h in hazards] == [("person", Severity.CRITICAL)]


def _one_person_hazard(result):
    people = [h for h in result.hazards if h.category == "person"]
    assert len(people) == 1, [(h.label, h.severity.value) for h in result.hazards]
    return people[0]


@pytest.mark.parametrize("distance_m", [1.0, 1.5])
def test_simulated_lying_person_is_one_critical_person_with_keypoints(pipeline, distance_m) -> None:
    frame, truth = render(person_scene("lying", distance_m), noise=NoiseModel(), seed=1)
    pipeline.semantic_map = map_from_truth(truth)
    result = pipeline.process(frame)
    h = _one_person_hazard(result)
    assert result.hazards == [h]  # no part of the body as a thing
    assert h.severity is Severity.CRITICAL and h.evidence.rule == "person"
    assert "pose" in h.sources and h.reason.startswith("person lying on the floor")
    p = h.evidence.person
    assert p.posture == LYING and p.certain and p.placed_from == "depth"
    assert [k.name for k in p.keypoints] == list(KEYPOINT_NAMES)
    placed = [k for k in p.keypoints if k.position_camera_m is not None]
    assert len(placed) >= 10
    assert max(k.height_above_floor_m for k in placed) < 0.5
    assert result.timings_ms["person"] > 0
    # The JSON document carries the keypoints, and reads back the same.
    doc = result.to_json()["hazards"][0]["details"]["person"]
    assert doc["posture"] == LYING and len(doc["keypoints"]) == 17
    back = evidence_from_json(evidence_to_json(h.evidence)).person
    assert back.posture == p.posture and back.keypoints[5].name == "left_shoulder"
    assert back.keypoints[5].px == pytest.approx(p.keypoints[5].px, abs=1e-3)


def test_simulated_standing_person_seen_whole_is_not_a_hazard(pipeline) -> None:
    frame, truth = render(
        person_scene("standing", 2.5, camera_pitch_deg=25.0), noise=NoiseModel(), seed=1
    )
    pipeline.semantic_map = map_from_truth(truth)
    result = pipeline.process(frame)
    assert result.hazards == []
    (h,) = [h for h in result.ruled_out if h.category == "person"]
    assert h.reason.startswith("person standing") and h.evidence.person.posture == STANDING


def test_the_person_stage_can_be_turned_off(tmp_path) -> None:
    path = tmp_path / "p.toml"
    path.write_text("[pipeline]\nfind_people = false\n[person]\nmin_person_score = 0.45\n")
    cfg = PipelineConfig.from_file(path)
    assert cfg.find_people is False and cfg.person.min_person_score == 0.45
    pipe = Pipeline(cfg)
    assert pipe.pose is None
    frame, truth = render(person_scene("lying", 1.5), noise=NoiseModel(), seed=1)
    pipe.semantic_map = map_from_truth(truth)
    result = pipe.process(frame)
    assert all(h.evidence.person is None for h in result.hazards + result.ruled_out)


def test_no_person_like_object_costs_no_pose_run(pipeline) -> None:
    from fallguard.sim import paper_scene

    frame, truth = render(paper_scene(), noise=NoiseModel(), seed=0)
    pipeline.semantic_map = map_from_truth(truth)
    calls = []
    real = pipeline.pose.estimate
    pipeline.pose.estimate = lambda crop: calls.append(crop.shape) or real(crop)
    try:
        result = pipeline.process(frame)
    finally:
        del pipeline.pose.estimate
    # No person-like object: the pose model is not run (its time: fallguard bench pipeline).
    assert calls == [] and "person" in result.timings_ms
    assert all(h.evidence.person is None for h in result.hazards + result.ruled_out)


def test_a_person_lying_ahead_costs_one_pose_run(pipeline) -> None:
    # The bench's person (`fallguard bench pipeline`, "sim person lying 1.5 m"): its body's
    # two rotations side by side in one run, found there; its torso, a piece of the body
    # found whole, is not tried again.
    frame, truth = render(person_scene("lying", 1.5), noise=NoiseModel(), seed=1)
    pipeline.semantic_map = map_from_truth(truth)
    calls = []
    real = pipeline.pose.estimate
    pipeline.pose.estimate = lambda crop: calls.append(crop.shape) or real(crop)
    try:
        h = _one_person_hazard(pipeline.process(frame))
    finally:
        del pipeline.pose.estimate
    assert h.severity is Severity.CRITICAL and h.evidence.person.posture == LYING
    assert len(calls) == 1 and calls[0][0] == calls[0][1]  # one square: the pair


def test_evaluate_people_counts_lying_found_and_standing_flagged(pipeline) -> None:
    cases = []
    for posture, d, pitch in (("lying", 1.5, 40.0), ("standing", 2.5, 25.0)):
        frame, truth = render(
            person_scene(posture, d, camera_pitch_deg=pitch), noise=NoiseModel(), seed=1
        )
        cases.append((posture, d, frame, truth))
    rep = evaluate_people(pipeline, cases)
    assert rep["lying"]["found"] == 1 and rep["lying"]["by_distance"] == {"1.5 m": [1, 1]}
    assert rep["standing"]["wrongly_flagged"] == 0 and rep["standing"]["n"] == 1
    assert rep["lying"]["as_thing"] == 0
    assert rep["median_person_ms"] > 0 and not math.isnan(rep["median_person_ms"])


@pytest.mark.shared
@pytest.mark.parametrize("turns", [1, 3])
def test_real_photo_lying_on_a_real_frame_is_a_critical_person(
    shared_data, pipeline, turns
) -> None:
    from fallguard.io.sources import open_source
    from fallguard.models.sample_images import person_photo
    from person_scenes import paste_person

    photo = person_photo("darknet-person")
    if photo is None:
        pytest.skip("Debian's darknet photos are not installed")
    src = open_source(shared_data / "nyu_living")
    frame = src.load_record(next(r for r in src.records if r.depth_path is not None))
    floor, _ = detect_obstacles(frame)
    pasted = paste_person(frame, floor, photo.rgb, "lying", 1.7, 2.4, turns)
    pipeline.semantic_map = None
    result = pipeline.process(pasted.frame)
    h = _one_person_hazard(result)
    assert h.severity is Severity.CRITICAL and h.evidence.person.posture == LYING
    assert "pose" in h.sources
    # The hazard holds the pasted body. Known weakness: depth pieces near the body (the
    # frame's furniture) may be joined to it, so its box can be larger than the photo's.
    from fallguard.boxes import box_overlap_min

    assert box_overlap_min(h.box_px, pasted.box_px) >= 0.9, (h.box_px, pasted.box_px)


@pytest.mark.parametrize(
    ("distance_m", "yaw_deg"),
    [
        (2.0, 0.0),  # across the view: a round body resampled square-on, not flattened
        (2.5, 180.0),
        (2.5, 40.0),
        (3.0, 180.0),  # the head beyond the top of the view
        (3.0, 90.0),
        # Along the view at 1 m: the torso close below the camera is ruled out by its
        # raised bottom, so the keypoints' depth is taken outside the candidate's mask.
        (1.0, 90.0),
    ],
)
def test_simulated_far_lying_person_is_a_critical_person(pipeline, distance_m, yaw_deg) -> None:
    frame, truth = render(
        person_scene("lying", distance_m, yaw_deg=yaw_deg), noise=NoiseModel(), seed=1
    )
    pipeline.semantic_map = map_from_truth(truth)
    h = _one_person_hazard(pipeline.process(frame))
    assert h.severity is Severity.CRITICAL and h.evidence.person.posture == LYING
    assert h.evidence.person.placed_from == "depth" and h.evidence.person.certain


@pytest.mark.parametrize(
    ("size", "centroid", "joins"),
    [
        ((0.11, 0.05, 0.35), (0.1, 0.0, 2.2), True),  # a leg, 0.2 m from the person
        ((0.3, 0.2, 0.1), (0.1, 0.0, 2.2), False),  # a squat box at the person's feet
        ((0.11, 0.05, 0.35), (0.1, 0.0, 3.5), False),  # upright, but 1.5 m behind
    ],
)
def test_a_detector_person_takes_the_upright_pieces_in_its_box(size, centroid, joins) -> None:
    det = Detection2D((10.0, 0.0, 90.0, 60.0), 0, "person", 0.6)
    rgb = replace(_localized(det), box_width_m=0.5, box_height_m=0.9)
    piece = NamedDepthObject(_piece(0, (40, 20, 60, 60), centroid))
    thing = _fused(2, "unknown object", "other", None, [piece], (40.0, 20.0, 60.0, 60.0))
    thing.size_m = np.array(size)
    fused = [_fused(1, "person", "person", rgb, box=det.box_px), thing]
    out = attach_people(fused, [], [piece.obj], [det])
    assert [o.category for o in out] == (["person"] if joins else ["person", "other"])
    assert len(out[0].depth) == int(joins)
    assert out[0].person is None and "pose" not in out[0].sources


def test_a_person_box_cut_by_the_top_edge_is_not_refuted_by_depth() -> None:
    # A standing person seen to the knees: its depth ends where the view does.
    det = Detection2D((20.0, 0.0, 50.0, 60.0), 0, "person", 0.6)
    piece = _piece(0, (20, 0, 50, 60), (0.0, 0.0, 2.0))
    obj = _fused(1, "person", "person", _localized(det), [NamedDepthObject(piece)], det.box_px)
    obj.top_height_m, obj.bottom_height_m = 0.25, 0.0
    hazards, ruled_out, _ = apply_rules([obj], RulesConfig(), _ctx())
    assert hazards == [] and [h.label for h in ruled_out] == ["person"]
    assert ruled_out[0].reason.startswith("person not lying")


def _upright(k: int, box, x_m: float, size=(0.11, 0.08, 0.3)) -> FusedObject:
    piece = _piece(k, tuple(int(v) for v in box), (x_m, 0.0, 2.5))
    obj = _fused(k, "unknown object", "other", None, [NamedDepthObject(piece)], box)
    obj.size_m = np.array(size)
    obj.top_height_m, obj.bottom_height_m = size[2], 0.03
    return obj


@pytest.mark.parametrize(
    ("second_box", "second_x_m", "second_size", "legs"),
    [
        ((60.0, 20.0, 80.0, 60.0), 0.1, (0.12, 0.09, 0.27), True),  # a pair, one cut
        ((60.0, 20.0, 80.0, 60.0), 0.9, (0.12, 0.09, 0.27), False),  # 1 m apart
        ((60.0, 20.0, 80.0, 60.0), 0.1, (0.3, 0.25, 0.2), False),  # beside a squat thing
    ],
)
def test_two_uprights_running_off_the_top_are_a_standing_persons_legs(
    second_box, second_x_m, second_size, legs
) -> None:
    first = _upright(1, (20.0, 0.0, 40.0, 60.0), -0.1)
    objs = [first, _upright(2, second_box, second_x_m, second_size)]
    hazards, ruled_out, _ = apply_rules(objs, RulesConfig(), _ctx())
    if legs:
        assert hazards == [] and all("standing person's legs" in h.reason for h in ruled_out)
    else:
        assert len(hazards) == 2


def test_two_uprights_in_view_are_not_legs() -> None:
    objs = [_upright(1, (20.0, 20.0, 40.0, 60.0), -0.1), _upright(2, (60.0, 20.0, 80.0, 60.0), 0.1)]
    hazards, _, _ = apply_rules(objs, RulesConfig(), _ctx())
    assert len(hazards) == 2  # two bottles side by side
