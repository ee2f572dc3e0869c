"""Rule-based fall-hazard severity (paper: "Hazard classification").

The rules, their order and their parameters are documented in
:mod:`fallguard.rules.config` (``RulesConfig``); a user rule file overrides any key.
``apply_rules`` turns fused objects into :class:`~fallguard.vocab.hazard.Hazard`
verdicts, each with the reason of its verdict, and says which rules could not be applied
(no map, no pose, no floor).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from fallguard.depth.types import DepthObject, FloorPlane
from fallguard.depth.walls import VerticalSurface
from fallguard.fusion.fuse import FusedObject, depth_pieces_alone
from fallguard.models.pose import KEYPOINT_NAMES
from fallguard.person import UNKNOWN, PersonFinding
from fallguard.rules.config import RulesConfig
from fallguard.rules.semantic_map import SemanticMap
from fallguard.vocab.categories import MIN_SIZE_M, OTHER
from fallguard.vocab.hazard import (
    ClassifierGuess,
    ClassifierLabel,
    Hazard,
    HazardEvidence,
    PersonEvidence,
    PersonKeypoint,
    RejectedLabel,
    Severity,
)


@dataclass
class RuleContext:
    """What the rules can use besides the objects.

    Attributes
    ----------
    semantic_map : SemanticMap or None
    has_pose : bool
        ``T_world_camera`` known (map rules need world positions).
    has_floor : bool
        A floor plane was found (heights above the floor are known).
    support_not_floor : bool
        No floor, but the support plane in view is known not to be the floor (a table
        below the camera-height prior or the pose): objects are not on the floor.
    image_height_px : int
        For "the box is cut by the image edge" tests.
    min_size_m : dict of category to metres
        Smallest physical size of the categories that only hold big things (furniture,
        people): the one table of ``fallguard.vocab.categories`` (``NamingConfig.min_size_m``,
        which the pipeline passes here), used by the depth-support rule.
    floor : FloorPlane or None
        The frame's floor with its measured noise: the range rule's cut and each
        hazard's ``min_detectable_height_m``. None: unknown.
    walls : list of VerticalSurface
        The frame's large vertical surfaces (camera frame), for the structure rules.
    """

    semantic_map: SemanticMap | None = None
    has_pose: bool = False
    has_floor: bool = False
    support_not_floor: bool = False
    image_height_px: int = 0
    min_size_m: dict[str, float] = field(default_factory=lambda: dict(MIN_SIZE_M))
    floor: FloorPlane | None = None
    walls: list[VerticalSurface] = field(default_factory=list)

    @property
    def map_applies(self) -> bool:
        """The map rules can be applied (a map and a pose): then the map, not the
        geometric wall rules, decides what is a fixed part of the home."""
        return self.semantic_map is not None and self.has_pose


def _fmt(v: float) -> str:
    return f"{v:.2f}"


Verdict = tuple[Severity, str, str]
"""(severity, reason, rule name) of one object."""


def _footprint_side_m(size_m: np.ndarray | None, cfg: RulesConfig) -> float:
    """Side (m) of the square world footprint of the map tests: the object's larger floor
    size (``size_m`` is (length, width, height)), at least ``min_footprint_m``."""
    if size_m is None:
        return cfg.min_footprint_m
    horiz = np.asarray(size_m, dtype=np.float64)[:2]
    side = float(np.nanmax(horiz)) if np.isfinite(horiz).any() else cfg.min_footprint_m
    return max(side, cfg.min_footprint_m)


def _norm_m(position_m: np.ndarray | None) -> float:
    """Distance of a camera-frame position from the camera (m); NaN when unknown."""
    if position_m is None:
        return float("nan")
    return float(np.linalg.norm(np.asarray(position_m, dtype=np.float64)))


def _depth_top_m(obj: FusedObject) -> float:
    """Highest point above the floor that depth measured for a detection (m): its depth
    pieces' tops and the top of its RGB-path depth segment; NaN without either (no depth
    or no floor: the detection cannot be checked)."""
    tops = [obj.top_height_m] if obj.depth else []
    if obj.rgb is not None and not obj.rgb.fallback:
        tops.append(obj.rgb.top_height_m)
    tops = [t for t in tops if math.isfinite(t)]
    return max(tops) if tops else float("nan")


def _is_lying(obj: FusedObject, cfg: RulesConfig, ctx: RuleContext) -> tuple[bool | None, str]:
    """Whether a person lies on the floor, from geometry, and the evidence.

    None means "possibly": the box is wide, but with no height above the floor known (no
    floor plane, no depth) nothing confirms that the person is down rather than close by
    or cut by the image edge.
    """
    x0, y0, x1, y1 = obj.box_px
    aspect = (x1 - x0) / max(1e-6, y1 - y0)
    bottom, top = obj.bottom_height_m, obj.top_height_m
    bottom_known = math.isfinite(bottom)
    bottom_ok = not bottom_known or bottom <= cfg.lying_max_bottom_height_m
    cut_at_top = y0 <= cfg.lying_top_edge_px  # the person's top out of view: unknown
    if math.isfinite(top) and not cut_at_top:
        if top <= cfg.lying_max_top_height_m and bottom_ok:
            return True, f"top {_fmt(top)} m above the floor (<= {cfg.lying_max_top_height_m})"
        return False, f"top {_fmt(top)} m above the floor"
    if aspect >= cfg.lying_min_box_aspect and bottom_ok:
        why = f"box {aspect:.1f}x wider than tall (>= {cfg.lying_min_box_aspect})"
        if not bottom_known:
            return None, f"{why}, but no height above the floor to confirm it"
        return True, why
    return False, f"box aspect {aspect:.1f}"


def _person_by_pose(obj: FusedObject, cfg: RulesConfig) -> Verdict | None:
    """The verdict of the pose model's posture (its keypoints' heights above the floor);
    None without a finding or when it could not tell the posture."""
    p = obj.person
    if p is None or p.posture == UNKNOWN:
        return None
    if p.on_floor:
        return cfg.person_lying, f"person {p.posture} on the floor ({p.reason}): a fall", "person"
    return Severity.NONE, f"person {p.posture} ({p.reason}): not a trip hazard", "person"


def _person(obj: FusedObject, cfg: RulesConfig, ctx: RuleContext) -> Verdict:
    """A person is a hazard only lying (or sitting) on the floor (a fall): by the pose
    model's keypoints when it told the posture, else by the geometry of the object."""
    if verdict := _person_by_pose(obj, cfg):
        return verdict
    lying, why = _is_lying(obj, cfg, ctx)
    if lying is None:
        return cfg.person_maybe_lying, f"person possibly lying ({why}): check", "person"
    if lying:
        return cfg.person_lying, f"person lying on the floor ({why}): a fall", "person"
    return Severity.NONE, f"person not lying ({why}): not a trip hazard", "person"


def _depth_m(position_camera_m: np.ndarray | None) -> float:
    """Depth (camera z, m) of a camera-frame position; NaN when unknown."""
    if position_camera_m is None:
        return float("nan")
    return float(np.asarray(position_camera_m, dtype=np.float64)[2])


def _min_detectable_m(position_camera_m: np.ndarray | None, ctx: RuleContext) -> float:
    """The smallest height depth tells from the floor at that position (m); NaN unknown."""
    if ctx.floor is None:
        return float("nan")
    return ctx.floor.min_detectable_height_m(_depth_m(position_camera_m))


def _beyond_range(
    position_camera_m: np.ndarray | None, cfg: RulesConfig, ctx: RuleContext
) -> Verdict | None:
    """Ruled out beyond the depth at which the measured noise still shows a thing
    ``detectable_height_m`` tall (without floor noise: beyond ``max_reliable_distance_m``)."""
    distance_m = _norm_m(position_camera_m)
    floor = ctx.floor
    if floor is not None and floor.found and floor.noise is not None:
        depth_m = _depth_m(position_camera_m)
        min_h = floor.min_detectable_height_m(depth_m)
        if not (math.isfinite(min_h) and min_h > cfg.detectable_height_m):
            return None
        return (
            Severity.NONE,
            f"{_fmt(distance_m)} m from the camera: depth noise there hides things below "
            f"{_fmt(min_h)} m (> {cfg.detectable_height_m}): beyond the depth sensor's "
            "reliable range",
            "range",
        )
    if not (math.isfinite(distance_m) and distance_m > cfg.max_reliable_distance_m):
        return None
    return (
        Severity.NONE,
        f"{_fmt(distance_m)} m from the camera (> {cfg.max_reliable_distance_m}): beyond the "
        "depth sensor's reliable range",
        "range",
    )


def _depth_refutation(obj: FusedObject, ctx: RuleContext, cfg: RulesConfig) -> str | None:
    """Why the depth refutes a detection of a big-things category (its depth stays lower
    than the category's minimum size), or None.

    A person's box cut by the image's top edge (``lying_top_edge_px``) is not refuted:
    the body goes on above the view, so the depth's top is only where the view ends (a
    standing person seen from a robot: the legs up to the knees). Furniture keeps the
    test there: a false table box over low things on the floor reaches the edge too."""
    min_size = ctx.min_size_m.get(obj.category)
    if min_size is None or "rgb" not in obj.sources:
        return None
    if obj.category == "person" and obj.box_px[1] <= cfg.lying_top_edge_px:
        return None
    top = _depth_top_m(obj)
    if not (math.isfinite(top) and top < min_size):
        return None
    return (
        f"'{obj.label}' ({obj.category}) is at least {_fmt(min_size)} m tall, but the depth "
        f"in its box reaches {_fmt(top)} m above the floor"
    )


def _unsupported_by_depth(obj: FusedObject, ctx: RuleContext, cfg: RulesConfig) -> Verdict | None:
    """Ruled out: a detection of a big-things category whose depth stays too low."""
    why = _depth_refutation(obj, ctx, cfg)
    if why is None:
        return None
    return Severity.NONE, f"not supported by depth: {why}", "depth_support"


def refute_label(obj: FusedObject, ctx: RuleContext, cfg: RulesConfig) -> FusedObject:
    """The object to judge: when depth refutes the detector's label (the depth-support
    rule) and the detection holds depth pieces, the pieces without that label (the depth
    object is real, the label was wrong: a 6 cm rock called "bench"); else ``obj``.

    The rejected label is kept in ``rejected_labels`` (the hazard's details). A person
    the pose model found keeps its label: a body lying on the floor is low.
    """
    if obj.person is not None:
        return obj
    why = _depth_refutation(obj, ctx, cfg)
    if why is None or not obj.depth:
        return obj
    return depth_pieces_alone(obj, RejectedLabel(obj.label, obj.category, "detector", why))


def _above_floor(bottom_m: float, cfg: RulesConfig, bottom_hidden: bool = False) -> Verdict | None:
    """Ruled out: its bottom is on a table or shelf. With its bottom hidden by a nearer
    surface, ``bottom_m`` is its lowest visible point: what it stands on is no higher,
    so up to ``occluded_max_bottom_height_m`` it is not on a table."""
    if not (math.isfinite(bottom_m) and bottom_m > cfg.max_bottom_height_m):
        return None
    if bottom_hidden and bottom_m <= cfg.occluded_max_bottom_height_m:
        return None
    return (
        Severity.NONE,
        f"bottom {_fmt(bottom_m)} m above the floor (> {cfg.max_bottom_height_m}): "
        "on a table or shelf",
        "height",
    )


def _off_the_floor(bottom_m: float, ctx: RuleContext) -> Verdict | None:
    """Ruled out: no floor in view and the support plane seen is not the floor, so an
    object of unknown height above the floor stands on that plane (a table), not on it."""
    if not ctx.support_not_floor or math.isfinite(bottom_m):
        return None
    return (
        Severity.NONE,
        "height above the floor unknown, and the plane in view is not the floor (a table): "
        "not on the floor",
        "height",
    )


def _fixed_part(
    position_world_m: np.ndarray,
    side_m: float,
    footprint_world_xy_m: np.ndarray | None,
    semantic_map: SemanticMap,
    cfg: RulesConfig,
) -> Verdict | None:
    """Ruled out: its footprint (its points' world (x, y), else a square of ``side_m``
    about its position) lies on occupied map cells."""
    pts = footprint_world_xy_m
    if pts is not None and len(pts):
        frac = semantic_map.occupied_fraction_points(pts, cfg.map_tolerance_m)
    else:
        xy = np.asarray(position_world_m[:2], dtype=np.float64)
        frac = semantic_map.occupied_fraction(xy, (side_m, side_m))
    if frac < cfg.fixed_part_min_occupied_fraction:
        return None
    return (
        Severity.NONE,
        f"{frac:.0%} of its footprint on occupied map cells: a fixed part of the home",
        "map",
    )


def _tall_thin(size_m: np.ndarray | None, cfg: RulesConfig) -> Verdict | None:
    """Ruled out: a tall thin upright (door jamb, post, a standing person's legs)."""
    if size_m is None:
        return None
    length, _, height = (float(v) for v in np.asarray(size_m, dtype=np.float64)[:3])
    w = cfg.walls
    if not (height >= w.tall_min_height_m and length <= w.thin_max_width_m):
        return None
    return (
        Severity.NONE,
        f"tall thin structure ({_fmt(height)} m tall, {_fmt(length)} m across; >= "
        f"{w.tall_min_height_m} and <= {w.thin_max_width_m}): a door jamb or post, not a "
        "trip hazard",
        "structure",
    )


def _upright_thin(obj: FusedObject, cfg: RulesConfig) -> bool:
    """A depth-only object tall and thin enough to be a leg (``legs_min_upright``)."""
    if obj.rgb is not None or not obj.depth or obj.size_m is None:
        return False
    if obj.position_camera_m is None:
        return False
    size = np.asarray(obj.size_m, dtype=np.float64)
    width, height = float(size[:2].min()), float(size[2])
    w = cfg.walls
    return width <= w.thin_max_width_m and height >= w.legs_min_upright * width


def standing_legs(objects: Sequence[FusedObject], cfg: RulesConfig) -> set[int]:
    """Indices of the objects that pair as a standing person's legs (``legs_min_upright``,
    ``legs_max_apart_m``): two upright thin depth-only objects side by side, one of them
    cut by the image's top edge."""
    legs = [k for k, o in enumerate(objects) if _upright_thin(o, cfg)]
    out: set[int] = set()
    for a, i in enumerate(legs):
        for j in legs[a + 1 :]:
            oi, oj = objects[i], objects[j]
            assert oi.position_camera_m is not None and oj.position_camera_m is not None
            apart = float(np.linalg.norm(oi.position_camera_m - oj.position_camera_m))
            cut = min(oi.box_px[1], oj.box_px[1]) <= cfg.lying_top_edge_px
            if cut and apart <= cfg.walls.legs_max_apart_m:
                out.update((i, j))
    return out


def _by_a_wall(
    points_camera_m: np.ndarray | None,
    top_m: float,
    category: str,
    walls: list[VerticalSurface],
    cfg: RulesConfig,
) -> Verdict | None:
    """Ruled out: its points lie on a vertical surface (part of a wall), or it stands
    against one and is furniture-tall (furniture by the wall)."""
    w = cfg.walls
    if points_camera_m is None or not len(points_camera_m) or category not in w.categories:
        return None
    for wall in walls:
        along = wall.along_m(points_camera_m)
        inside = (along >= wall.start_m - w.span_margin_m) & (along <= wall.end_m + w.span_margin_m)
        if not inside.mean() >= w.part_of_wall_min_fraction:
            continue
        dist = wall.distance_m(points_camera_m)
        tol = max(w.on_wall_min_m, w.on_wall_k_sigma * wall.residual_m)
        on = float(np.mean(np.abs(dist) <= tol))
        size = f"{_fmt(wall.top_height_m - wall.bottom_height_m)} m x {_fmt(wall.length_m)} m"
        if on >= w.part_of_wall_min_fraction and category == OTHER:
            return (
                Severity.NONE,
                f"{on:.0%} of its points within {_fmt(tol)} m of a vertical surface "
                f"({size}): part of a wall",
                "wall",
            )
        nearest = float(np.min(np.abs(dist)))
        overhang = max(wall.end_m - float(along.max()), float(along.min()) - wall.start_m)
        if (
            nearest <= w.by_wall_max_distance_m
            and top_m >= w.by_wall_min_top_m
            and overhang >= w.by_wall_min_overhang_m
        ):
            return (
                Severity.NONE,
                f"{_fmt(top_m)} m tall and {_fmt(nearest)} m from a vertical surface ({size}; "
                f"<= {w.by_wall_max_distance_m}): furniture by the wall",
                "wall",
            )
    return None


def _points_camera_m(obj: FusedObject) -> np.ndarray | None:
    """The stored camera points of an object's depth pieces, (N, 3); None without."""
    pts = [d.obj.points_camera_m for d in obj.depth if d.obj.points_camera_m is not None]
    return np.concatenate([np.asarray(p) for p in pts], axis=0) if pts else None


def _furniture(
    position_world_m: np.ndarray | None,
    side_m: float,
    semantic_map: SemanticMap | None,
    cfg: RulesConfig,
) -> Verdict:
    """Furniture by a wall is normal; in mid-room (or without a map to tell) it is not."""
    if semantic_map is None or position_world_m is None:
        return (
            cfg.furniture_no_map,
            "furniture; no map (or pose) to tell a wall's side from mid-room",
            "furniture",
        )
    xy = np.asarray(position_world_m[:2], dtype=np.float64)
    dist = max(float(semantic_map.distance_to_occupied(xy)) - 0.5 * side_m, 0.0)
    if dist <= cfg.furniture_wall_distance_m:
        return (
            Severity.NONE,
            f"furniture {_fmt(dist)} m from a wall (<= {cfg.furniture_wall_distance_m}): normal",
            "furniture",
        )
    wall = "no wall in the map" if not math.isfinite(dist) else f"{_fmt(dist)} m"
    return (
        cfg.furniture_mid_room,
        f"furniture in mid-room ({wall} from the nearest wall)",
        "furniture",
    )


def _by_category(category: str, bottom_m: float, cfg: RulesConfig) -> Verdict:
    """The category's severity for what is left on the floor."""
    sev = cfg.by_category.get(category, cfg.default)
    where = "on the floor"
    if not math.isfinite(bottom_m):
        where = "(height above the floor unknown: maybe on a table)"
        if sev.rank > cfg.height_unknown.rank:
            sev = cfg.height_unknown
            where = f"(height above the floor unknown: maybe on a table, so {sev.value})"
    if category == "animal":
        return sev, f"animal {where}: it moves", "category"
    return sev, f"{category} object {where}", "category"


def judge(obj: FusedObject, cfg: RulesConfig, ctx: RuleContext) -> Verdict:
    """(severity, reason, rule name) of one object by the rules of ``RulesConfig``, in
    their order: person, range, depth support, height, map (fixed part), structure
    (tall thin; walls without a map), furniture, category."""
    if obj.category == "person":
        return _person(obj, cfg, ctx)
    verdict = _beyond_range(obj.position_camera_m, cfg, ctx) or _unsupported_by_depth(obj, ctx, cfg)
    if verdict is not None:
        return verdict
    # Furniture stands on the floor unless the depth at its box's bottom says otherwise:
    # its pieces alone (a chair's seat) do not put it on a table.
    floor_by_definition = obj.category == "furniture" and not math.isfinite(obj.support_height_m)
    hidden = bool(obj.depth) and obj.rgb is None and all(d.obj.bottom_occluded for d in obj.depth)
    if not floor_by_definition and (verdict := _above_floor(obj.bottom_height_m, cfg, hidden)):
        return verdict
    if verdict := _off_the_floor(obj.bottom_height_m, ctx):
        return verdict
    side = _footprint_side_m(obj.size_m, cfg)
    world = obj.position_world_m
    if ctx.semantic_map is not None and world is not None:
        verdict = _fixed_part(world, side, obj.footprint_world_xy_m, ctx.semantic_map, cfg)
        if verdict is not None:
            return verdict
    if obj.depth:
        verdict = _tall_thin(obj.size_m, cfg)
        if verdict is None and not ctx.map_applies:
            verdict = _by_a_wall(
                _points_camera_m(obj), obj.top_height_m, obj.category, ctx.walls, cfg
            )
        if verdict is not None:
            return verdict
    if obj.category == "furniture":
        return _furniture(world, side, ctx.semantic_map, cfg)
    return _by_category(obj.category, obj.bottom_height_m, cfg)


def ruled_out_by_place(
    piece: DepthObject, cfg: RulesConfig, ctx: RuleContext
) -> tuple[str, str] | None:
    """(reason, rule name) when the range, height, map or structure rules rule out a
    depth piece by where it is alone, whatever it is; None otherwise.

    The same verdicts as :func:`judge` of the piece as an unnamed depth-only object: the
    pipeline classifies only the pieces these rules leave.
    """
    bottom_m = float(piece.bottom_height_m)
    verdict = (
        _beyond_range(piece.centroid_camera_m, cfg, ctx)
        or _above_floor(bottom_m, cfg, piece.bottom_occluded)
        or _off_the_floor(bottom_m, ctx)
    )
    world = piece.centroid_world_m
    if verdict is None and ctx.semantic_map is not None and world is not None:
        side = _footprint_side_m(np.asarray(piece.extent_m, dtype=np.float64), cfg)
        verdict = _fixed_part(world, side, piece.points_world_xy_m, ctx.semantic_map, cfg)
    if verdict is None:
        verdict = _tall_thin(np.asarray(piece.extent_m, dtype=np.float64), cfg)
    if verdict is None and not ctx.map_applies:
        # an unnamed piece: the category of what no label names
        verdict = _by_a_wall(
            piece.points_camera_m, float(piece.top_height_m), OTHER, ctx.walls, cfg
        )
    return None if verdict is None else (verdict[1], verdict[2])


def rules_not_applied(ctx: RuleContext) -> list[str]:
    """Warnings naming the rules that could not be applied for want of map, pose or floor."""
    out = []
    if ctx.semantic_map is None:
        out.append(
            "no semantic map: the fixed-part (occupied cells) and furniture-by-the-wall rules "
            "were not applied"
        )
    elif not ctx.has_pose:
        out.append(
            "no camera pose: objects have no world position, so the map rules were not applied"
        )
    if not ctx.has_floor and not ctx.support_not_floor:
        out.append(
            "no floor plane: heights above the floor are unknown, so the on-a-table rule and "
            "the lying-person height test were not applied"
        )
    return out


def _vec(v: np.ndarray | None) -> tuple[float, float, float] | None:
    """A finite 3-vector as a tuple of floats; None when unknown or not finite."""
    if v is None:
        return None
    a = np.asarray(v, dtype=np.float64)
    return None if not np.all(np.isfinite(a)) else (float(a[0]), float(a[1]), float(a[2]))


def _finite_or_none(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _person_evidence(p: PersonFinding) -> PersonEvidence:
    """The output's view of a pose-model finding (plain tuples, None where unknown)."""
    keypoints = tuple(
        PersonKeypoint(
            name=name,
            score=float(p.keypoint_scores[i]),
            px=(float(p.keypoints_px[i, 0]), float(p.keypoints_px[i, 1])),
            position_camera_m=_vec(p.keypoints_camera_m[i]),
            height_above_floor_m=_finite_or_none(float(p.heights_above_floor_m[i])),
        )
        for i, name in enumerate(KEYPOINT_NAMES)
    )
    return PersonEvidence(
        posture=p.posture,
        certain=bool(p.certain),
        placed_from=p.placed_from,
        score=float(p.score),
        rotation_deg=float(p.rotation_deg),
        reason=p.reason,
        keypoints=keypoints,
    )


def _evidence(obj: FusedObject, rule: str, min_detectable_m: float) -> HazardEvidence:
    """What the verdict of ``obj`` rests on (the JSON document's ``details``)."""
    ev = HazardEvidence(
        rule=rule,
        min_detectable_height_m=_finite_or_none(min_detectable_m),
        label_rule=obj.label_rule,
        top_height_m=_finite_or_none(obj.top_height_m),
        support_height_m=_finite_or_none(obj.support_height_m),
        position_camera_rgb_m=_vec(obj.rgb_position_camera_m),
        position_camera_depth_m=_vec(obj.depth_position_camera_m),
        rejected_labels=tuple(obj.rejected_labels),
        parts=tuple(obj.parts),
        person=None if obj.person is None else _person_evidence(obj.person),
    )
    if obj.rgb is not None:
        ev.localization = obj.rgb.method
        ev.detector_label = obj.rgb.detection.class_name
        ev.detector_score = float(obj.rgb.detection.score)
    if obj.depth:
        ev.depth_ids = tuple(int(d.obj.id) for d in obj.depth)
        labels = next((d.labels for d in obj.depth if d.labels), [])
        ev.classifier_labels = tuple(
            ClassifierLabel(c.label, c.wordnet_id, float(c.probability)) for c in labels
        )
        ev.name_from_thing = next((d.from_thing for d in obj.depth if d.labels), None)
        guess = next((d.guess for d in obj.depth if d.guess is not None), None)
        if guess is not None:
            ev.classifier_guess = ClassifierGuess(
                guess.label, guess.category, float(guess.probability)
            )
    return ev


def to_hazard(
    obj: FusedObject,
    severity: Severity,
    reason: str,
    rule: str,
    min_detectable_height_m: float = float("nan"),
) -> Hazard:
    """The schema object of a fused object and its verdict (with the smallest height depth
    could have seen at its place, NaN when unknown)."""
    size = None
    if obj.size_m is not None:
        s = np.asarray(obj.size_m, dtype=np.float64)
        size = tuple(float(x) if np.isfinite(x) else float("nan") for x in s[:3])
    return Hazard(
        id=obj.id,
        label=obj.label,
        category=obj.category,
        severity=severity,
        reason=reason,
        sources=obj.sources,
        score=float(obj.score),
        box_px=tuple(float(v) for v in obj.box_px),  # type: ignore[arg-type]
        position_camera_m=_vec(obj.position_camera_m),
        position_world_m=_vec(obj.position_world_m),
        height_above_floor_m=_finite_or_none(obj.bottom_height_m),
        size_m=size,  # type: ignore[arg-type]
        evidence=_evidence(obj, rule, min_detectable_height_m),
    )


def apply_rules(
    objects: list[FusedObject], config: RulesConfig, ctx: RuleContext
) -> tuple[list[Hazard], list[Hazard], list[str]]:
    """Verdicts for all objects: :func:`judge` of each, and the pairs of
    :func:`standing_legs` ruled out (a rule on two objects at once).

    Returns
    -------
    hazards : kept objects (severity above none), most severe first, then nearest
    ruled_out : the others, each with its reason
    warnings : the rules that could not be applied
    """
    hazards: list[Hazard] = []
    ruled_out: list[Hazard] = []
    legs = standing_legs(objects, config)
    for k, obj in enumerate(objects):
        obj = refute_label(obj, ctx, config)
        sev, reason, rule = judge(obj, config, ctx)
        if k in legs and sev is not Severity.NONE:
            sev, reason, rule = (
                Severity.NONE,
                "a thin upright beside another, running off the image's top edge: a "
                "standing person's legs, not a trip hazard",
                "structure",
            )
        h = to_hazard(obj, sev, reason, rule, _min_detectable_m(obj.position_camera_m, ctx))
        (hazards if h.is_hazard else ruled_out).append(h)

    def dist(h: Hazard) -> float:
        return float(np.linalg.norm(h.position_camera_m)) if h.position_camera_m else math.inf

    hazards.sort(key=lambda h: (-h.severity.rank, dist(h)))
    return hazards, ruled_out, rules_not_applied(ctx)
