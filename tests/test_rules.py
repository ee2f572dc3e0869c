"""Hazard rules: each rule with its reason, the rule file, and what cannot be applied."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fallguard.depth.types import DepthObject
from fallguard.errors import InputError
from fallguard.fusion.fuse import FusedObject, fuse
from fallguard.naming.name import NamedDepthObject
from fallguard.rules.config import RulesConfig
from fallguard.rules.judge import RuleContext, apply_rules, judge, ruled_out_by_place
from fallguard.rules.semantic_map import map_from_boxes
from fallguard.vocab.hazard import Severity

CFG = RulesConfig()

# A 4 x 3 m room: walls 10 cm thick around x in [0, 4], y in [-1.5, 1.5]; a cabinet box.
ROOM = map_from_boxes(
    [
        ((0.0, 0.0), (0.1, 3.1)),
        ((4.0, 0.0), (0.1, 3.1)),
        ((2.0, -1.5), (4.1, 0.1)),
        ((2.0, 1.5), (4.1, 0.1)),
        ((3.0, -1.2), (0.8, 0.5)),  # cabinet in the map
    ],
    (-0.2, -1.7, 4.2, 1.7),
)


def _obj(
    label="book",
    category="book/paper",
    world=(2.0, 0.0, 0.05),
    bottom=0.0,
    top=0.05,
    bbox=(100.0, 200.0, 200.0, 260.0),
    size=(0.25, 0.17, 0.03),
    sources=("rgb",),
) -> FusedObject:
    return FusedObject(
        id=1,
        sources=sources,
        label=label,
        category=category,
        score=0.7,
        label_rule="test",
        box_px=bbox,
        position_camera_m=np.array([0.0, 0.5, 2.0]),
        position_world_m=None if world is None else np.asarray(world, dtype=np.float64),
        bottom_height_m=bottom,
        top_height_m=top,
        size_m=None if size is None else np.asarray(size, dtype=np.float64),
    )


MAP = RuleContext(ROOM, has_pose=True, has_floor=True, image_height_px=480)
NOMAP = RuleContext(None, has_pose=True, has_floor=True, image_height_px=480)


# Every section and key of the rule-file format, at the default values.
FULL_RULE_FILE = """
schema = "fallguard.rules"
version = 1
[range]
max_reliable_distance_m = 4.0
[height]
max_bottom_height_m = 0.15
[map]
fixed_part_min_occupied_fraction = 0.5
map_tolerance_m = 0.1
furniture_wall_distance_m = 0.5
min_footprint_m = 0.05
[person]
lying_max_top_height_m = 0.6
lying_min_box_aspect = 1.3
lying_max_bottom_height_m = 0.3
lying_top_edge_px = 8.0
[severity]
person_lying = "critical"
person_maybe_lying = "high"
furniture_mid_room = "moderate"
furniture_no_map = "moderate"
default = "high"
height_unknown = "moderate"
[severity.by_category]
animal = "moderate"
"""


def test_rule_file_format_reads_every_key(tmp_path: Path) -> None:
    assert RulesConfig.from_file(None) == RulesConfig()
    p = tmp_path / "rules.toml"
    p.write_text(FULL_RULE_FILE)
    assert RulesConfig.from_file(p) == RulesConfig()
    # Each key is used: changing one changes that parameter, read by its flat name too.
    p.write_text(FULL_RULE_FILE.replace("min_footprint_m = 0.05", "min_footprint_m = 0.07"))
    cfg = RulesConfig.from_file(p)
    assert cfg.map.min_footprint_m == cfg.min_footprint_m == 0.07
    assert cfg.map_tolerance_m == 0.1 and cfg.person_lying is Severity.CRITICAL


def test_thing_on_the_floor_is_high() -> None:
    sev, reason, rule = judge(_obj(), CFG, MAP)
    assert sev is Severity.HIGH and rule == "category"
    assert reason == "book/paper object on the floor"


def test_animal_is_moderate() -> None:
    sev, reason, _ = judge(_obj("cat", "animal", size=(0.45, 0.25, 0.3)), CFG, MAP)
    assert sev is Severity.MODERATE and reason == "animal on the floor: it moves"


def test_object_on_a_table_is_discarded() -> None:
    sev, reason, rule = judge(_obj("cup", "bottle/cup", bottom=0.72, top=0.8), CFG, MAP)
    assert sev is Severity.NONE and rule == "height"
    assert reason == "bottom 0.72 m above the floor (> 0.15): on a table or shelf"
    # just below the threshold it stays
    assert judge(_obj(bottom=0.14), CFG, MAP)[0] is Severity.HIGH


def test_a_thing_of_unknown_height_is_at_most_moderate(tmp_path: Path) -> None:
    no_floor = RuleContext(None, has_pose=False, has_floor=False, image_height_px=480)
    sev, reason, rule = judge(
        _obj(world=None, bottom=float("nan"), top=float("nan")), CFG, no_floor
    )
    assert sev is Severity.MODERATE and rule == "category"
    assert reason == (
        "book/paper object (height above the floor unknown: maybe on a table, so moderate)"
    )
    # an animal is moderate anyway: nothing is capped
    cat = _obj("cat", "animal", world=None, bottom=float("nan"), size=(0.45, 0.25, 0.3))
    assert judge(cat, CFG, no_floor) == (
        Severity.MODERATE,
        "animal (height above the floor unknown: maybe on a table): it moves",
        "category",
    )
    # the cap is a rule-file setting
    rules = tmp_path / "rules.toml"
    rules.write_text('[severity]\nheight_unknown = "high"\n')
    thing = _obj(world=None, bottom=float("nan"), top=float("nan"))
    assert judge(thing, RulesConfig.from_file(rules), no_floor)[0] is Severity.HIGH
    # with a floor the same thing is high
    assert judge(_obj(world=None), CFG, no_floor)[0] is Severity.HIGH


def test_object_on_occupied_cells_is_a_fixed_part() -> None:
    sev, reason, rule = judge(_obj("box", "other", world=(3.0, -1.2, 0.4)), CFG, MAP)
    assert sev is Severity.NONE and rule == "map"
    assert "100% of its footprint on occupied map cells" in reason


def test_furniture_by_the_wall_is_normal_and_mid_room_is_moderate() -> None:
    chair = dict(label="chair", category="furniture", size=(0.5, 0.5, 0.9))  # l, w, h
    # 0.5 m chair centred 0.55 m from the inner face of the x=0 wall (face at 0.05)
    sev, reason, rule = judge(_obj(world=(0.6, 0.0, 0.4), **chair), CFG, MAP)
    assert sev is Severity.NONE and rule == "furniture"
    assert reason == "furniture 0.30 m from a wall (<= 0.5): normal"
    sev, reason, _ = judge(_obj(world=(2.0, 0.0, 0.4), **chair), CFG, MAP)
    assert sev is Severity.MODERATE
    # nearest occupied cell: the mapped cabinet corner, 1.10 m from the cell centre
    assert reason == "furniture in mid-room (0.85 m from the nearest wall)"


def test_without_a_map_the_map_rules_are_reported_not_applied() -> None:
    hazards, _ruled_out, warnings = apply_rules(
        [_obj("box", "other", world=(3.0, -1.2, 0.4))], CFG, NOMAP
    )
    assert len(hazards) == 1 and hazards[0].severity is Severity.HIGH
    assert any("no semantic map" in w for w in warnings)
    sev, reason, _ = judge(_obj("chair", "furniture"), CFG, NOMAP)
    assert sev is Severity.MODERATE and "no map" in reason
    # A map but no pose: also not applied, and said so.
    _, _, w2 = apply_rules([], CFG, RuleContext(ROOM, has_pose=False, has_floor=True))
    assert any("no camera pose" in w for w in w2)
    _, _, w3 = apply_rules([], CFG, RuleContext(ROOM, has_pose=True, has_floor=False))
    assert any("no floor plane" in w for w in w3)


def test_person_standing_is_ruled_out_lying_is_critical() -> None:
    standing = _obj("person", "person", bottom=0.0, top=1.7, bbox=(300, 50, 360, 400))
    sev, reason, _ = judge(standing, CFG, MAP)
    assert (
        sev is Severity.NONE
        and reason == "person not lying (top 1.70 m above the floor): not a trip hazard"
    )
    lying = _obj("person", "person", bottom=0.0, top=0.35, bbox=(200, 300, 450, 380))
    sev, reason, _ = judge(lying, CFG, MAP)
    assert sev is Severity.CRITICAL
    assert reason == "person lying on the floor (top 0.35 m above the floor (<= 0.6)): a fall"
    # Unknown heights (no depth, no floor): a wide box is only a possible fall (high), since
    # nothing tells a person lying down from one close by or cut by the image edge.
    flat = _obj(
        "person", "person", bottom=float("nan"), top=float("nan"), bbox=(100, 300, 400, 400)
    )
    sev, reason, _ = judge(flat, CFG, MAP)
    assert sev is Severity.HIGH
    assert reason == (
        "person possibly lying (box 3.0x wider than tall (>= 1.3), but no height above the "
        "floor to confirm it): check"
    )
    # A known bottom on the floor with the top cut off confirms it.
    cut = _obj("person", "person", bottom=0.05, top=float("nan"), bbox=(100, 0, 400, 100))
    assert judge(cut, CFG, MAP)[0] is Severity.CRITICAL
    tall = _obj("person", "person", bottom=float("nan"), top=float("nan"), bbox=(100, 0, 200, 400))
    assert judge(tall, CFG, MAP)[0] is Severity.NONE
    # Cut by the top image edge: the measured top is not the person's top, use the box.
    legs = _obj("person", "person", bottom=0.0, top=0.5, bbox=(300, 0, 360, 300))
    assert judge(legs, CFG, MAP)[0] is Severity.NONE
    # ... also when the detector's box ends a few pixels inside the image.
    legs = _obj("person", "person", bottom=0.0, top=0.41, bbox=(255, 3.7, 388, 207))
    assert judge(legs, CFG, MAP)[0] is Severity.NONE


def test_apply_rules_every_object_has_a_reason_and_order() -> None:
    objs = [
        _obj("cat", "animal", world=(1.5, 0.5, 0.1)),
        _obj("cup", "bottle/cup", bottom=0.7),
        _obj("book", "book/paper"),
    ]
    for i, o in enumerate(objs, 1):
        o.id = i
    hazards, ruled_out, warnings = apply_rules(objs, CFG, MAP)
    assert [h.label for h in hazards] == ["book", "cat"]  # high before moderate
    assert [h.label for h in ruled_out] == ["cup"]
    assert all(h.reason for h in hazards + ruled_out)
    assert warnings == []
    assert hazards[0].evidence.rule == "category"


def test_user_rule_file_overrides(tmp_path: Path) -> None:
    p = tmp_path / "rules.toml"
    p.write_text(
        '[height]\nmax_bottom_height_m = 0.8\n[severity]\ndefault = "moderate"\n'
        '[severity.by_category]\nanimal = "high"\n'
    )
    cfg = RulesConfig.from_file(p)
    assert cfg.max_bottom_height_m == 0.8 and cfg.default is Severity.MODERATE
    assert cfg.by_category["animal"] is Severity.HIGH
    assert cfg.furniture_wall_distance_m == 0.5  # untouched default
    assert judge(_obj("cup", "bottle/cup", bottom=0.72), cfg, MAP)[0] is Severity.MODERATE


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("[height]\nmax_bottom = 1\n", r"unknown \[height\] key\(s\) max_bottom"),
        ("[colour]\na = 1\n", r"unknown section\(s\) colour"),
        ('[severity]\ndefault = "deadly"\n', r"\[severity\] default: unknown severity 'deadly'"),
        ('[severity.by_category]\nunicorn = "high"\n', "unknown category 'unicorn'"),
        ('[severity.by_category]\nanimal = "bad"\n', r"by_category\] animal: unknown severity"),
        ("[severity]\nby_category = 1\n", r"\[severity\.by_category\] must be a table"),
        ('[height]\nmax_bottom_height_m = "high"\n', "max_bottom_height_m must be float"),
        ("[height]\nmax_bottom_height_m = true\n", "max_bottom_height_m must be float"),
        ("height = 1\n", r"\[height\] must be a table"),
        ("version = 2\n", "version must be one of 1, got 2"),
        ("[height\n", "cannot read the rules file"),
    ],
)
def test_bad_rule_files(tmp_path: Path, text: str, problem: str) -> None:
    p = tmp_path / "rules.toml"
    p.write_text(text)
    with pytest.raises(InputError, match=problem):
        RulesConfig.from_file(p)


def test_missing_rule_file() -> None:
    with pytest.raises(InputError, match="rules file not found"):
        RulesConfig.from_file("/nonexistent/rules.toml")


def test_object_beyond_the_reliable_range_is_ruled_out_with_the_reason() -> None:
    far = _obj("unknown object", "other", sources=("depth",))
    far.position_camera_m = np.array([1.0, 0.5, 4.3])  # 4.44 m from the camera
    sev, reason, rule = judge(far, CFG, NOMAP)
    assert sev is Severity.NONE and rule == "range"
    assert reason == "4.44 m from the camera (> 4.0): beyond the depth sensor's reliable range"
    near = _obj("unknown object", "other", sources=("depth",))
    near.position_camera_m = np.array([0.0, 0.5, 3.9])
    assert judge(near, CFG, NOMAP)[0] is Severity.HIGH
    # A person lying far away is still a fall: the person rule comes first.
    lying = _obj("person", "person", bottom=0.0, top=0.4, size=(1.6, 0.5, 0.4))
    lying.position_camera_m = np.array([0.0, 0.5, 5.0])
    assert judge(lying, CFG, NOMAP)[0] is Severity.CRITICAL
    # The range is configurable.
    wide = RulesConfig.from_dict({"range": {"max_reliable_distance_m": 5.0}}, "t.toml")
    assert judge(far, wide, NOMAP)[0] is Severity.HIGH


def _detected(label: str, category: str, segment_top_m: float, fallback: bool = False):
    from fallguard.models.types import Detection2D
    from fallguard.rgb.localize import LocalizedDetection

    obj = _obj(label, category, world=None, bottom=0.0, top=segment_top_m, size=(1.0, 0.7, 0.3))
    obj.rgb = LocalizedDetection(
        Detection2D(obj.box_px, 60, label, 0.5),
        obj.position_camera_m,
        None,
        "floor_ray" if fallback else "double_threshold",
        0 if fallback else 5000,
        fallback,
        bottom_height_m=0.0,
        top_height_m=float("nan") if fallback else segment_top_m,
    )
    if fallback:
        obj.top_height_m = float("nan")
    return obj


def test_big_category_detection_not_supported_by_depth_is_ruled_out() -> None:
    # An image-filling "diningtable" on a carpet: the depth in its box is the floor and a
    # laptop, 0.22 m at most; no table is under 0.3 m.
    sev, reason, rule = judge(_detected("diningtable", "furniture", 0.22), CFG, NOMAP)
    assert sev is Severity.NONE and rule == "depth_support"
    assert reason == (
        "not supported by depth: 'diningtable' (furniture) is at least 0.30 m tall, but the "
        "depth in its box reaches 0.22 m above the floor"
    )
    # A real chair (seat and back 0.5-0.9 m) is furniture as before.
    sev, _, rule = judge(_detected("chair", "furniture", 0.85), CFG, NOMAP)
    assert sev is Severity.MODERATE and rule == "furniture"
    # Without depth in the box (floor ray) the detection cannot be checked: kept.
    assert judge(_detected("chair", "furniture", 0.0, fallback=True), CFG, NOMAP)[0] is (
        Severity.MODERATE
    )
    # Small categories are not checked: the 2 cm book seen by the RGB path stays high.
    assert judge(_detected("book", "book/paper", 0.02), CFG, NOMAP)[0] is Severity.HIGH
    # A depth-only object named furniture is a real thing: not this rule.
    dep = _obj("file", "furniture", top=0.2, sources=("depth",))
    assert judge(dep, CFG, NOMAP)[2] == "furniture"
    # People: the lying-person rule comes first, unchanged (a lying person is 0.25 m tall).
    lying = _detected("person", "person", 0.25)
    lying.box_px = (100.0, 300.0, 400.0, 420.0)
    assert judge(lying, CFG, NOMAP)[0] is Severity.CRITICAL
    # The minimum sizes are the naming stage's table, passed in the context.
    ctx = RuleContext(None, has_pose=True, has_floor=True, min_size_m={"furniture": 0.2})
    assert judge(_detected("diningtable", "furniture", 0.22), CFG, ctx)[0] is Severity.MODERATE


def _piece(camera, world, bottom, points_world_xy=None) -> DepthObject:
    return DepthObject(
        mask=np.zeros((480, 640), dtype=bool),
        box_px=(100, 200, 140, 230),
        centroid_camera_m=np.asarray(camera, dtype=np.float64),
        centroid_world_m=None if world is None else np.asarray(world, dtype=np.float64),
        extent_m=np.array([0.3, 0.2, 0.1]),
        top_height_m=bottom + 0.1,
        bottom_height_m=bottom,
        footprint_area_m2=0.06,
        n_points=300,
        mean_color=np.zeros(3, dtype=np.uint8),
        points_world_xy_m=None if points_world_xy is None else np.asarray(points_world_xy),
    )


@pytest.mark.parametrize(
    ("piece", "rule"),
    [
        (_piece([0.0, 0.5, 2.0], (2.0, 0.0, 0.05), 0.0), None),
        (_piece([0.0, 0.5, 4.5], (4.5, 0.0, 0.05), 0.0), "range"),
        (_piece([0.0, 0.2, 2.0], (2.0, 0.0, 0.75), 0.7), "height"),
        (_piece([0.5, 0.5, 2.0], (3.0, -1.2, 0.05), 0.0), "map"),
        # the map test by its stored points: centroid mid-room, points on the cabinet
        (_piece([0.0, 0.5, 2.0], (2.0, 0.0, 0.05), 0.0, [(3.0, -1.2), (3.1, -1.1)]), "map"),
        (_piece([0.0, 0.5, 2.0], None, 0.0), None),  # no pose: no map test
    ],
)
def test_place_precheck_is_the_judge_of_the_piece_alone(piece: DepthObject, rule) -> None:
    (alone,) = fuse([], [NamedDepthObject(piece)])
    sev, reason, judged = judge(alone, CFG, MAP)
    got = ruled_out_by_place(piece, CFG, MAP)
    if rule is None:
        assert got is None and sev is not Severity.NONE
    else:
        assert got == (reason, rule) and judged == rule and sev is Severity.NONE


@pytest.mark.parametrize(
    ("piece_label", "expected_label", "expected_category"),
    [
        (None, "unknown object", "other"),  # piece not classified: an unknown thing
        ("tabby", "tabby", "animal"),  # piece named by the classifier: its name
    ],
)
def test_depth_refutes_the_detector_label_not_the_depth_object(
    piece_label: str | None, expected_label: str, expected_category: str
) -> None:
    # A 6 cm rock called "bench": its depth piece is real, the label is not.
    from fallguard.models.types import Classification

    bench = _detected("bench", "furniture", 0.06)
    piece = _piece([0.0, 0.5, 1.7], None, 0.0)
    piece.top_height_m = 0.06
    named = NamedDepthObject(piece)
    if piece_label is not None:
        named.labels = [Classification(piece_label, "n02123045", 0.9)]
        named.label, named.category, named.score = piece_label, "animal", 0.9
    bench.depth = [named]
    hazards, ruled_out, _ = apply_rules([bench], CFG, NOMAP)
    assert not ruled_out and len(hazards) == 1
    (h,) = hazards
    assert (h.label, h.category, h.sources) == (expected_label, expected_category, ("depth",))
    assert h.severity is CFG.by_category.get(expected_category, CFG.default)
    assert h.box_px == tuple(float(v) for v in piece.box_px)
    (rejected,) = h.evidence.rejected_labels
    assert (rejected.label, rejected.category, rejected.source) == (
        "bench",
        "furniture",
        "detector",
    )
    assert rejected.reason == (
        "'bench' (furniture) is at least 0.30 m tall, but the depth in its box reaches "
        "0.06 m above the floor"
    )
    # Without a depth piece the refuted detection is ruled out, as before.
    alone = _detected("bench", "furniture", 0.06)
    assert apply_rules([alone], CFG, NOMAP)[1][0].evidence.rule == "depth_support"


@pytest.mark.parametrize(
    ("bottom", "hidden", "rule"),
    [
        (0.17, False, "height"),  # its bottom in view 17 cm up: on something
        (0.17, True, None),  # a nearer surface hides its bottom: on the floor as far as seen
        (0.29, True, None),
        (0.31, True, "height"),  # above the lowest table: it may stand on one
        (0.7, True, "height"),  # behind a monitor on a desk
    ],
)
def test_a_hidden_bottom_is_not_on_a_table_below_the_lowest_table_height(
    bottom: float, hidden: bool, rule: str | None
) -> None:
    piece = _piece([0.0, 0.3, 2.9], None, bottom)
    piece.bottom_occluded = hidden
    (alone,) = fuse([], [NamedDepthObject(piece)])
    sev, _, judged = judge(alone, CFG, NOMAP)
    got = ruled_out_by_place(piece, CFG, NOMAP)
    if rule is None:
        assert got is None and sev is Severity.HIGH
    else:
        assert got is not None and got[1] == judged == rule and sev is Severity.NONE
