"""Fusion: merge RGB-path and depth-path results that are the same physical object.

Matching
--------
A depth object and an RGB detection are the same object when their pixel boxes
overlap (intersection over the *smaller* box >= ``min_box_overlap``: the depth box
misses the part of the object inside the floor margin, and the RGB box holds some
floor, so plain IoU understates the match) and their 3D positions are within
``max_distance_m`` (RGB: segmented box-centre position; depth: centroid). When the RGB
detection has no 3D position, the box overlap alone decides, with the stricter
``min_box_overlap_no_3d``. A depth piece whose box is much smaller than the detection's
(below ``min_area_ratio`` of its area) is not part of it. Each depth object joins its
best RGB detection (highest overlap, weighted by 3D closeness); one detection may absorb
several depth pieces of the same object (a cat split at its legs). Before matching, RGB
detections of different classes on the same object (IoU >= ``duplicate_iou``, left by
per-class NMS) are reduced to the best one.

Big multi-part objects (``extent_categories``: furniture) are cut by the depth path into
many pieces (a chair's seat, back, column, base star and castors; the depth path must
keep touching objects apart, so it cannot know they are one). In a second pass, each
piece left over from the first whose box lies in such a detection's box and whose 3D
centroid lies within the object's plausible extent (``extent_distance_factor`` times the
detection's larger box side in metres, about its position) joins it, whatever its size.
Only a detection whose depth supports its category's minimum size (its depth segment or
first-pass pieces reach that high above the floor; the naming stage's size table) may
absorb pieces this way: a false "bench" box on a ball must not swallow the ball, and a
false image-filling "diningtable" over a carpet must not swallow what lies on it; without
a floor (heights unknown) there is no second pass. A piece the classifier named as
another category (a cat under the chair) does not join either.

Depth pieces no detection explains are grouped: pieces that touch (within the depth
noise at their range), or stand under one overhang (a table's legs under its top), and
whose union is still one object's size are one fused object (a six-pack, a chrome
stand, a box cut by a shadow, a table's legs), with the union's geometry (below)
and the box holding the pieces' boxes. Unnamed pieces join each other and one named
category; pieces of one category with different labels are a *pile* listing its
``parts``; touching pieces of different named categories stay separate, since each name
carries its own severity (:mod:`fallguard.fusion.pieces` says why).

Label rule (the better-supported label)
---------------------------------------
The detector's label is preferred: it was given to a box around the whole object by a
model that only reports above its score threshold, whereas the classifier saw a crop
three times the object's size, mostly context, and spreads its probability over 1000
classes (its probabilities are not comparable to a detector score).
- If both labels fall in the same ontology category, the detector's label is kept
  (``cat`` rather than ``tabby``) and the score is the larger of the two.
- If they disagree, the classifier's label replaces the detector's only when its summed
  category probability is at least ``classifier_override_probability`` and higher than
  the detector's score; otherwise the detector's label stays.
- A depth piece that was not classified leaves the detector's label.
The rule applied is written to ``label_rule`` so every verdict can be explained.

Geometry of a merged object: the depth centroid of its pieces (measured from their own
points) is its position; its bottom and top are the lowest and highest of its pieces
(and of the RGB box's bottom-centre support, see below); its size is that of the union
of its pieces (their points' rectangle on the floor, when the pipeline stored the points
and the floor is known; else the largest piece's); the RGB box (the whole visible
object) is its box. Both positions are kept.

Support: the depth in the RGB box's bottom-centre region (``support_height_m`` of the
localization) is where the object stands. An object whose box bottom meets the floor
there stands on the floor even when its depth segment or pieces are higher up (a chair
seen by its seat): the fused bottom is the lowest of its pieces' bottoms (RGB only: of
its depth segment's) and the support.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from fallguard.boxes import box_areas, box_iou, box_overlaps
from fallguard.depth.config import DepthConfig
from fallguard.depth.types import DepthObject, FloorPlane
from fallguard.fusion.pieces import GroupingConfig, group_pieces
from fallguard.naming.config import NamingConfig
from fallguard.naming.name import NamedDepthObject, size_misfit
from fallguard.person import PersonFinding
from fallguard.rgb.localize import LocalizedDetection
from fallguard.vocab.categories import MIN_SIZE_M, OTHER, UNNAMED
from fallguard.vocab.hazard import RejectedLabel
from fallguard.vocab.ontology import category_of


@dataclass
class FusionConfig:
    """Parameters of the fusion.

    Attributes
    ----------
    min_box_overlap : float
        Intersection over the smaller box, for a match with 3D positions.
    min_box_overlap_no_3d : float
        The same when the RGB detection has no 3D position.
    min_area_ratio : float
        The depth piece's box must be at least this fraction of the detection's box: a
        cat inside a wrong image-filling "diningtable" box stays a cat.
    max_distance_m : float
        Largest 3D distance between the two positions of one object.
    extent_distance_factor : float
        Second pass (see the module doc): a leftover piece joins a detection of the
        ``extent_categories`` when its centroid is within this fraction of the
        detection's larger box side (metres) of the detection's position.
    extent_categories : tuple of str
        Ontology categories of big multi-part objects. Furniture: on the real TUM office
        frame the two chairs' seats, backs, base stars and castors (up to 13 pieces) join
        their chairs; on 20 simulated clutter scenes no object is swallowed (recall
        unchanged), since a false furniture box without depth support absorbs nothing.
    duplicate_iou : float
        RGB boxes overlapping by this IoU are the same object (different classes).
    classifier_override_probability : float
        Least summed category probability with which the classifier's label replaces a
        disagreeing detector label (it must also beat the detector's score).
    grouping : GroupingConfig
        Which depth pieces no detection explains are one thing
        (:mod:`fallguard.fusion.pieces`).
    person_piece_min_upright : float
        A depth-only object whose box overlaps a detector's person box by
        ``min_box_overlap`` joins that person (:mod:`fallguard.fusion.people`) when it is
        at least this many times taller than its footprint is long, and its centroid lies
        within the person's extent (as for ``extent_categories``) of the person's position:
        an upright leg, cut off from the body by dark trousers or by the image's top edge
        (simulated legs standing 1-3 m ahead: 2.2 to 5 times). Squat things at a person's
        feet (a toy, a shoe, a box: at most about as tall as long) stay things.
    person_piece_keypoint_score : float
        A depth-only object joins a person found lying or sitting on the floor (a
        `critical` hazard, whatever it holds) when a keypoint of that person scoring at
        least this much lies in the object's box and the object lies within
        ``person_piece_max_limb_m`` of a placed keypoint: a limb the pose model saw but
        whose depth piece the body's candidate left out (a lying body's legs beyond its
        crop). A standing person is not a hazard, so a thing at its feet is never joined
        this way.
    person_piece_max_limb_m : float
        Largest distance of such a piece's centroid from the nearest placed keypoint,
        metres: a leg's length (about 0.53 of a 1.7 m adult's height).
    """

    min_box_overlap: float = 0.3
    min_box_overlap_no_3d: float = 0.6
    min_area_ratio: float = 0.1
    max_distance_m: float = 0.35
    extent_distance_factor: float = 0.6
    extent_categories: tuple[str, ...] = ("furniture",)
    duplicate_iou: float = 0.7
    classifier_override_probability: float = 0.6
    grouping: GroupingConfig = field(default_factory=GroupingConfig)
    person_piece_min_upright: float = 2.0
    person_piece_keypoint_score: float = 0.3
    person_piece_max_limb_m: float = 0.9


@dataclass
class FusedObject:
    """One physical object seen by one or both paths.

    Attributes
    ----------
    id : int
    sources : tuple of "rgb" / "depth"
    label, category : str
    score : float in [0, 1]
    label_rule : str
        Why this label (see module doc).
    box_px : (x0, y0, x1, y1)
    position_camera_m, position_world_m : ndarray (3,) or None
    rgb_position_camera_m, depth_position_camera_m : ndarray (3,) or None
    bottom_height_m, top_height_m : float (NaN unknown)
        Above the floor.
    support_height_m : float
        Height above the floor of the depth at the RGB box's bottom centre (NaN: unknown,
        or no RGB box).
    size_m : ndarray (3,) or None
        (length, width, height) along the floor's two in-plane axes (length >= width) and
        its normal, metres, NaN where unknown: the union of the depth pieces, or the RGB
        detection's ``size_m`` for an RGB-only object.
    rgb : LocalizedDetection or None
    depth : list of NamedDepthObject
    duplicates : list of LocalizedDetection
        Weaker RGB detections of other classes on the same object, dropped.
    rejected_labels : list of RejectedLabel
        Labels given to the object and refuted by its measurements (see
        :func:`depth_pieces_alone` and the size rule of the label rule).
    parts : list of str
        The labels of the pieces of a pile (several things reported as one); empty for
        one thing.
    person : PersonFinding or None
        The pose model's person on this object, with its posture (see
        `fallguard.fusion.people`); None when it found none.
    """

    id: int
    sources: tuple[str, ...]
    label: str
    category: str
    score: float
    label_rule: str
    box_px: tuple[float, float, float, float]
    position_camera_m: np.ndarray | None
    position_world_m: np.ndarray | None
    rgb_position_camera_m: np.ndarray | None = None
    depth_position_camera_m: np.ndarray | None = None
    bottom_height_m: float = float("nan")
    top_height_m: float = float("nan")
    size_m: np.ndarray | None = None
    support_height_m: float = float("nan")
    rgb: LocalizedDetection | None = None
    depth: list[NamedDepthObject] = field(default_factory=list)
    duplicates: list[LocalizedDetection] = field(default_factory=list)
    rejected_labels: list[RejectedLabel] = field(default_factory=list)
    parts: list[str] = field(default_factory=list)
    person: PersonFinding | None = None

    @property
    def footprint_world_xy_m(self) -> np.ndarray | None:
        """World (x, y) of the depth pieces' points, (N, 2), when the pipeline stored them
        in ``DepthObject.points_world_xy_m``; None otherwise."""
        pts = [d.obj.points_world_xy_m for d in self.depth if d.obj.points_world_xy_m is not None]
        return np.concatenate([np.asarray(p) for p in pts], axis=0) if pts else None

    @property
    def mask(self) -> np.ndarray | None:
        """Union of the depth pieces' pixel masks, or None for an RGB-only object."""
        if not self.depth:
            return None
        out = self.depth[0].obj.mask.copy()
        for d in self.depth[1:]:
            out |= d.obj.mask
        return out


def dedupe_detections(
    localized: list[LocalizedDetection], duplicate_iou: float
) -> tuple[list[LocalizedDetection], list[tuple[LocalizedDetection, LocalizedDetection]]]:
    """Drop the weaker of RGB detections that cover the same object with other classes.

    Returns (kept, [(dropped, kept_instead)]).
    """
    order = sorted(localized, key=lambda d: -d.detection.score)
    kept: list[LocalizedDetection] = []
    dropped: list[tuple[LocalizedDetection, LocalizedDetection]] = []
    for d in order:
        dup = next(
            (k for k in kept if box_iou(k.detection.box_px, d.detection.box_px) >= duplicate_iou),
            None,
        )
        if dup is None:
            kept.append(d)
        else:
            dropped.append((d, dup))
    kept.sort(key=lambda d: localized.index(d))
    return kept, dropped


def _extent_distance_m(rgb: LocalizedDetection, cfg: FusionConfig) -> float:
    """The plausible extent of a big multi-part object about its position (m):
    ``extent_distance_factor`` times its larger box side in metres (a chair's castors are
    far from the point at its box centre); NaN when its size is unknown."""
    side = np.array([rgb.box_width_m, rgb.box_height_m], dtype=np.float64)
    if not np.isfinite(side).any():
        return float("nan")
    return max(cfg.max_distance_m, cfg.extent_distance_factor * float(np.nanmax(side)))


def _match_scores(
    rgb_kept: list[LocalizedDetection],
    pieces: Sequence[DepthObject],
    cfg: FusionConfig,
    extent: bool = False,
) -> np.ndarray:
    """Match scores (D, P) of every detection with every depth piece: > 0 when the two
    are the same object by the matching rule, else -1.

    The score is the box overlap weighted by 3D closeness, so a piece inside two boxes
    (a cat in front of a chair) joins the detection it is nearest to in 3D. ``extent``:
    the second pass's rule for big multi-part objects (any piece size, the object's
    plausible extent instead of ``max_distance_m``). All pairs at once (a real office
    frame has ~35 pieces and ~12 boxes).
    """
    n_det, n_dep = len(rgb_kept), len(pieces)
    if n_det == 0 or n_dep == 0:
        return np.full((n_det, n_dep), -1.0)
    det = np.array([r.detection.box_px for r in rgb_kept], dtype=np.float64)
    dep = np.array([d.box_px for d in pieces], dtype=np.float64)
    overlap = box_overlaps(det, dep, "min")
    a_det, a_dep = box_areas(det)[:, None], box_areas(dep)[None, :]
    has_pos = np.array([r.position_camera_m is not None for r in rgb_kept])
    pos = np.array(
        [r.position_camera_m if r.position_camera_m is not None else np.zeros(3) for r in rgb_kept],
        dtype=np.float64,
    )
    cen = np.array([d.centroid_camera_m for d in pieces], dtype=np.float64)
    dist = np.sqrt(((pos[:, None, :] - cen[None, :, :]) ** 2).sum(-1))
    if extent:
        allowed = np.array([_extent_distance_m(r, cfg) for r in rgb_kept])[:, None]
    else:
        allowed = np.full((n_det, 1), cfg.max_distance_m)
    with np.errstate(invalid="ignore", divide="ignore"):
        ok = (overlap >= cfg.min_box_overlap) & (dist <= allowed)
        scores = np.where(ok, overlap * (1.0 - 0.5 * dist / allowed), -1.0)
    if extent:
        scores[~has_pos] = -1.0  # no position: no extent to test
    else:
        no_3d = np.where(overlap >= cfg.min_box_overlap_no_3d, overlap, -1.0)
        scores[~has_pos] = no_3d[~has_pos]
        # a small piece in a big box is another object (or the box is wrong)
        scores[a_dep < cfg.min_area_ratio * a_det] = -1.0
    return scores


def _supports_extent(
    rgb: LocalizedDetection,
    first_pass: list[DepthObject],
    cfg: FusionConfig,
    min_size_m: dict[str, float],
) -> bool:
    """Whether a detection may absorb leftover pieces by its extent: its category is one
    of ``extent_categories`` and its depth (segment top, first-pass pieces' tops) reaches
    the category's minimum size above the floor (unknown heights: no)."""
    cat = category_of(rgb.detection.class_name)
    if cat not in cfg.extent_categories:
        return False
    tops = [float(p.top_height_m) for p in first_pass]
    if not rgb.fallback:
        tops.append(float(rgb.top_height_m))
    tops = [t for t in tops if np.isfinite(t)]
    return bool(tops) and max(tops) >= min_size_m.get(cat, 0.0)


@dataclass
class Association:
    """Which depth piece belongs to which RGB detection, from geometry alone.

    Computed once per frame before the pieces are named (the pipeline names only the
    pieces no detection explains); :meth:`matches` then applies the one rule that needs
    the names: a piece named as another category does not join a detection by extent.

    Attributes
    ----------
    kept : list of LocalizedDetection
        The detections left after :func:`dedupe_detections`.
    dropped : list of (dropped, kept instead)
    first_pass : list of int
        Per depth piece, the index into ``kept`` of its detection by the same-object rule,
        or -1.
    extent_rows : list of int
        Indices into ``kept`` of the detections that may absorb pieces by their extent.
    extent_cols : list of int
        The pieces left over by the first pass (indices into the pieces).
    extent_scores : ndarray, shape (len(extent_rows), len(extent_cols)), float64
        Second-pass match scores (>= 0: a match), before the naming veto.
    """

    kept: list[LocalizedDetection]
    dropped: list[tuple[LocalizedDetection, LocalizedDetection]]
    first_pass: list[int]
    extent_rows: list[int] = field(default_factory=list)
    extent_cols: list[int] = field(default_factory=list)
    extent_scores: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def matches(self, categories: Sequence[str] | None = None) -> list[int]:
        """Index into ``kept`` of each piece's detection, or -1.

        ``categories``: the pieces' named categories; None (nothing named yet) is the
        same as all ``other``.
        """
        out = list(self.first_pass)
        if not self.extent_rows:
            return out
        row_cats = [category_of(self.kept[i].detection.class_name) for i in self.extent_rows]
        for col, k in enumerate(self.extent_cols):
            scores = self.extent_scores[:, col].copy()
            if categories is not None:
                # A piece the classifier named as something else (a cat under a chair)
                # stays apart.
                for row, cat in enumerate(row_cats):
                    if categories[k] not in (OTHER, cat):
                        scores[row] = -1.0
            row = int(np.argmax(scores))
            if scores[row] >= 0:
                out[k] = self.extent_rows[row]
        return out


def associate(
    localized: list[LocalizedDetection],
    pieces: Sequence[DepthObject],
    config: FusionConfig | None = None,
    min_size_m: dict[str, float] | None = None,
) -> Association:
    """Drop duplicate detections, then match the depth pieces to the detections.

    Two passes (module doc): the same-object rule, then, for the pieces left over, the
    extent rule of big multi-part objects (scores only: the naming veto is applied by
    :meth:`Association.matches`). ``min_size_m``: the naming stage's table of minimum
    sizes (default ``fallguard.vocab.categories.MIN_SIZE_M``).
    """
    cfg = config or FusionConfig()
    sizes = MIN_SIZE_M if min_size_m is None else min_size_m
    kept, dropped = dedupe_detections(localized, cfg.duplicate_iou)
    first = [-1] * len(pieces)
    if not kept or not pieces:
        return Association(kept, dropped, first)
    scores = _match_scores(kept, pieces, cfg)
    best = np.argmax(scores, axis=0)
    for k in range(len(pieces)):
        if scores[best[k], k] >= 0:
            first[k] = int(best[k])
    rows = [
        i
        for i, r in enumerate(kept)
        if _supports_extent(
            r, [d for d, m in zip(pieces, first, strict=True) if m == i], cfg, sizes
        )
    ]
    cols = [k for k in range(len(pieces)) if first[k] < 0]
    if not rows or not cols:
        return Association(kept, dropped, first)
    ext = _match_scores([kept[i] for i in rows], [pieces[k] for k in cols], cfg, extent=True)
    return Association(kept, dropped, first, rows, cols, ext)


class _Label(NamedTuple):
    label: str
    category: str
    score: float
    rule: str


def _label(rgb: LocalizedDetection, parts: list[NamedDepthObject], cfg: FusionConfig) -> _Label:
    """The label of a detection and its depth pieces by the label rule (module doc)."""
    det = rgb.detection
    rgb_cat = category_of(det.class_name)
    named = [p for p in parts if p.labels]
    if not named:
        why = parts[0].note if parts else ""
        return _Label(
            det.class_name, rgb_cat, det.score, f"detector label ({why or 'no depth label'})"
        )
    best = max(named, key=lambda p: p.obj.n_points)  # the largest piece speaks for the object
    if best.category == rgb_cat:
        return _Label(
            det.class_name,
            rgb_cat,
            max(det.score, best.score),
            f"detector '{det.class_name}' and classifier '{best.label}' agree on {rgb_cat}",
        )
    if best.score >= cfg.classifier_override_probability and best.score > det.score:
        return _Label(
            best.label,
            best.category,
            best.score,
            f"classifier '{best.label}' {best.category} {best.score:.2f} (>= "
            f"{cfg.classifier_override_probability}) overrides detector '{det.class_name}' "
            f"{det.score:.2f}",
        )
    return _Label(
        det.class_name,
        rgb_cat,
        det.score,
        f"detector '{det.class_name}' {det.score:.2f} kept over classifier '{best.label}' "
        f"{best.category} {best.score:.2f} (< {cfg.classifier_override_probability} or "
        "below the detector)",
    )


def _depth_label(dep: NamedDepthObject) -> _Label:
    """The label of a depth piece no detection explains: the classifier's, if any."""
    if dep.labels and dep.label == UNNAMED:
        rule = dep.note or "classifier unsure"
    elif dep.labels:
        rule = f"classifier top-{len(dep.labels)} vote for {dep.category}"
    else:
        rule = f"unnamed depth object ({dep.note or 'not classified'})"
    return _Label(dep.label, dep.category, dep.score, rule)


@dataclass
class _Geometry:
    """Where a fused object is and how big (the fields of :class:`FusedObject`)."""

    position_camera_m: np.ndarray | None
    position_world_m: np.ndarray | None
    depth_position_camera_m: np.ndarray | None
    bottom_height_m: float
    top_height_m: float
    size_m: np.ndarray | None


def _merged_geometry(
    rgb: LocalizedDetection | None, parts: list[NamedDepthObject], floor: FloorPlane | None
) -> _Geometry:
    """A detection with its depth pieces, or a group of depth pieces (``rgb`` None): the
    pieces' point-weighted centroid, their lowest bottom (or the box's support) and
    highest top, the size of their union."""
    main = max(parts, key=lambda p: p.obj.n_points)
    weights = np.array([p.obj.n_points for p in parts], dtype=np.float64)
    pts = np.array([p.obj.centroid_camera_m for p in parts])
    world = None if rgb is None else rgb.position_world_m
    if all(p.obj.centroid_world_m is not None for p in parts):
        wpts = np.array([p.obj.centroid_world_m for p in parts])
        world = (wpts * weights[:, None]).sum(0) / weights.sum()
    return _Geometry(
        position_camera_m=(pts * weights[:, None]).sum(0) / weights.sum(),
        position_world_m=world,
        depth_position_camera_m=main.obj.centroid_camera_m,
        bottom_height_m=_lowest(
            [p.obj.bottom_height_m for p in parts],
            float("nan") if rgb is None else rgb.support_height_m,
        ),
        top_height_m=max(p.obj.top_height_m for p in parts),
        size_m=_union_size_m(parts, floor),
    )


def _rgb_geometry(rgb: LocalizedDetection) -> _Geometry:
    """A detection no depth piece joined: its own localization."""
    return _Geometry(
        position_camera_m=rgb.position_camera_m,
        position_world_m=rgb.position_world_m,
        depth_position_camera_m=None,
        bottom_height_m=_lowest([_nanq(rgb.bottom_height_m)], rgb.support_height_m),
        top_height_m=_nanq(rgb.top_height_m),
        size_m=rgb.size_m,
    )


def _piece_geometry(obj: DepthObject) -> _Geometry:
    """A depth piece no detection explains: its own measurements."""
    centroid = np.asarray(obj.centroid_camera_m, dtype=np.float64)
    world = obj.centroid_world_m
    return _Geometry(
        position_camera_m=centroid,
        position_world_m=None if world is None else np.asarray(world, dtype=np.float64),
        depth_position_camera_m=centroid,
        bottom_height_m=float(obj.bottom_height_m),
        top_height_m=float(obj.top_height_m),
        size_m=np.asarray(obj.extent_m, dtype=np.float64),
    )


def _fused_object(
    rgb: LocalizedDetection | None, parts: list[NamedDepthObject], label: _Label, geo: _Geometry
) -> FusedObject:
    """The one constructor of fused objects (ids are given by :func:`build_fused`)."""
    box = rgb.detection.box_px if rgb is not None else _union_box(parts)
    return FusedObject(
        id=0,
        sources=(("rgb",) if rgb is not None else ()) + (("depth",) if parts else ()),
        label=label.label,
        category=label.category,
        score=label.score,
        label_rule=label.rule,
        box_px=tuple(float(v) for v in box),  # type: ignore[arg-type]
        position_camera_m=geo.position_camera_m,
        position_world_m=geo.position_world_m,
        rgb_position_camera_m=None if rgb is None else rgb.position_camera_m,
        depth_position_camera_m=geo.depth_position_camera_m,
        bottom_height_m=geo.bottom_height_m,
        top_height_m=geo.top_height_m,
        size_m=geo.size_m,
        support_height_m=float("nan") if rgb is None else float(rgb.support_height_m),
        rgb=rgb,
        depth=list(parts),
    )


def _union_box(parts: list[NamedDepthObject]) -> tuple[float, float, float, float]:
    """The pixel box (x0, y0, x1, y1) holding the boxes of depth pieces."""
    boxes = np.array([p.obj.box_px for p in parts], dtype=np.float64)
    x0, y0 = boxes[:, :2].min(0)
    x1, y1 = boxes[:, 2:].max(0)
    return float(x0), float(y0), float(x1), float(y1)


def _group_label(
    parts: list[NamedDepthObject], gap_m: float, under_ids: list[int]
) -> tuple[_Label, list[str]]:
    """The label of touching depth pieces reported as one object, and the parts of a
    pile: the largest named piece speaks for the group (all named pieces share its
    category, :func:`~fallguard.fusion.pieces.group_pieces`); named pieces of different
    labels make a pile, whose parts are their labels."""
    named = [p for p in parts if p.label != UNNAMED]
    speaker = max(named or parts, key=lambda p: p.obj.n_points)
    base = _depth_label(speaker)
    labels = sorted({p.label for p in named})
    what = f"pile of {', '.join(labels)}" if len(labels) > 1 else "one object"
    how = f"touching (gap {gap_m:.3f} m)"
    if under_ids:
        how += f" or under depth object {', '.join(f'#{i}' for i in under_ids)}"
    rule = f"{len(parts)} depth pieces {how} as {what}: {base.rule}"
    return base._replace(rule=rule), labels if len(labels) > 1 else []


def _lowest(bottoms_m: list[float], support_m: float) -> float:
    """The lowest finite of the bottoms and the box's bottom-centre support (NaN if none)."""
    vals = [float(v) for v in [*bottoms_m, support_m] if np.isfinite(v)]
    return min(vals) if vals else float("nan")


def _nanq(v: float | None) -> float:
    return float("nan") if v is None else float(v)


def _union_size_m(parts: list[NamedDepthObject], floor: FloorPlane | None) -> np.ndarray:
    """(length, width, height) of the union of depth pieces (m).

    Length and width: the smallest rectangle holding the pieces' points (stored by the
    pipeline in ``DepthObject.points_camera_m``) on the floor plane; height: highest top
    minus lowest bottom. Without points or floor: the largest piece's extent.
    """
    main = max(parts, key=lambda p: p.obj.n_points)
    size = np.asarray(main.obj.extent_m, dtype=np.float64).copy()
    if len(parts) == 1:
        return size
    size[2] = max(p.obj.top_height_m for p in parts) - min(p.obj.bottom_height_m for p in parts)
    pts = [p.obj.points_camera_m for p in parts]
    if floor is None or not floor.found or any(p is None or len(p) == 0 for p in pts):
        return size
    import cv2

    from fallguard.geometry import floor_basis  # the depth path's own floor axes

    e1, e2 = floor_basis(np.asarray(floor.normal_camera, dtype=np.float64))
    xyz = np.concatenate([np.asarray(p, dtype=np.float64) for p in pts], axis=0)
    xy = np.stack([xyz @ e1, xyz @ e2], axis=1).astype(np.float32)
    (_, _), (a, b), _ = cv2.minAreaRect(xy)
    size[0], size[1] = max(a, b), min(a, b)
    return size


def _size_checked(
    rgb: LocalizedDetection,
    parts: list[NamedDepthObject],
    label: _Label,
    geo: _Geometry,
    naming: NamingConfig,
) -> tuple[_Label, list[RejectedLabel]]:
    """The label, unless it is the detector's and its class cannot have the size its
    depth pieces measure (naming's size test): then the largest classified piece's label
    if that fits, else ``unknown object``; with the rejected label.

    People and animals keep their label (seen from behind, cut by the image edge or
    curled up they measure anything); a too-small big-things category is the
    depth-support rule's to refute (``fallguard.rules``).
    """
    rejected = [r for p in parts for r in p.rejected]
    if not parts or geo.size_m is None or label.label != rgb.detection.class_name:
        return label, rejected
    if label.category in ("person", "animal"):
        return label, rejected
    size = np.asarray(geo.size_m, dtype=np.float64)
    largest = float(np.nanmax(size)) if np.isfinite(size).any() else None
    big_only = label.category in naming.min_size_m
    lo_frac = 0.0 if big_only else naming.size_min_fraction
    why = size_misfit(label.label, largest, lo_frac, naming.size_max_factor)
    if why is None:
        return label, rejected
    rejected.append(RejectedLabel(label.label, label.category, "detector", why))
    fits = [
        p
        for p in parts
        if p.labels
        and p.label != UNNAMED
        and size_misfit(p.label, largest, lo_frac, naming.size_max_factor) is None
    ]
    if fits:
        best = max(fits, key=lambda p: p.obj.n_points)
        new = _Label(best.label, best.category, best.score, f"classifier '{best.label}'")
    else:
        new = _Label(UNNAMED, OTHER, 0.0, "unnamed depth object")
    rule = f"detector label '{label.label}' dropped ({why}): {new.rule}"
    return new._replace(rule=rule), rejected


def build_fused(
    association: Association,
    named: list[NamedDepthObject],
    config: FusionConfig | None = None,
    floor: FloorPlane | None = None,
    naming: NamingConfig | None = None,
    depth: DepthConfig | None = None,
) -> list[FusedObject]:
    """The fused objects of an association, once its pieces are named.

    Parameters
    ----------
    association : Association
        Of the same pieces, in the same order, as ``named``.
    named : depth pieces with their classifier labels
    config : FusionConfig (the label rule)
    floor : FloorPlane or None
        For the size of a union of pieces (None: the largest piece's size).
    naming : NamingConfig or None
        Its size test and minimum sizes drop a detector label that cannot have the
        measured size (None: the defaults).
    depth : DepthConfig or None
        Its depth noise model scales the gap by which depth-only pieces touch (None:
        the defaults).

    Returns
    -------
    list of FusedObject: merged ones and RGB-only ones in detection order, then
    depth-only ones (a group of touching pieces is one, see
    :mod:`fallguard.fusion.pieces`) in the order of their first piece; ids from 1.
    """
    cfg = config or FusionConfig()
    naming = naming or NamingConfig()
    kept = association.kept
    assigned: dict[int, list[NamedDepthObject]] = {i: [] for i in range(len(kept))}
    depth_only: list[NamedDepthObject] = []
    for dep, best in zip(named, association.matches([n.category for n in named]), strict=True):
        (assigned[best] if best >= 0 else depth_only).append(dep)
    out: list[FusedObject] = []
    for i, rgb in enumerate(kept):
        parts = assigned[i]
        geo = _merged_geometry(rgb, parts, floor) if parts else _rgb_geometry(rgb)
        label, rejected = _size_checked(rgb, parts, _label(rgb, parts, cfg), geo, naming)
        out.append(_fused_object(rgb, parts, label, geo))
        out[-1].rejected_labels = rejected
    out += _depth_only_objects(depth_only, cfg.grouping, floor, depth or DepthConfig())
    for d, instead in association.dropped:
        out[kept.index(instead)].duplicates.append(d)
    for k, f in enumerate(out, start=1):
        f.id = k
    return out


def _depth_only_objects(
    pieces: list[NamedDepthObject],
    grouping: GroupingConfig,
    floor: FloorPlane | None,
    depth: DepthConfig,
) -> list[FusedObject]:
    """The fused objects of the depth pieces no detection explains: one per group of
    pieces that are one thing (:func:`~fallguard.fusion.pieces.group_pieces`)."""
    plane = floor if floor is not None and floor.found else None
    groups = group_pieces(
        [p.obj.points_camera_m for p in pieces],
        [p.category for p in pieces],
        depth.sigma_z_m,
        None if plane is None else plane.normal_camera,
        float("nan") if plane is None else plane.offset_camera_m,
        grouping,
    )
    out = []
    for g in groups:
        parts = [pieces[k] for k in g.members]
        if len(parts) == 1:
            obj = _fused_object(None, parts, _depth_label(parts[0]), _piece_geometry(parts[0].obj))
        else:
            label, pile = _group_label(parts, g.gap_m, [pieces[k].obj.id for k in g.under])
            obj = _fused_object(None, parts, label, _merged_geometry(None, parts, floor))
            obj.parts = pile
        obj.rejected_labels = [r for p in parts for r in p.rejected]
        out.append(obj)
    return out


def depth_pieces_alone(obj: FusedObject, rejected: RejectedLabel) -> FusedObject:
    """The depth pieces of a merged object without its detection, whose label their
    depth refuted: they are judged as the depth object they are.

    The label is the largest classified piece's (``unknown object`` when none was
    classified); position, top and size stay those of the pieces (a merged object's
    already are); the bottom is the pieces' lowest (the box's support no longer counts);
    the box is the union of the pieces' boxes. ``rejected`` joins ``rejected_labels``.
    An object without depth pieces is returned unchanged.
    """
    if not obj.depth:
        return obj
    named = [p for p in obj.depth if p.labels and p.label != UNNAMED]
    best = max(named, key=lambda p: p.obj.n_points) if named else None
    label = best.label if best else UNNAMED
    return replace(
        obj,
        sources=("depth",),
        label=label,
        category=best.category if best else OTHER,
        score=best.score if best else 0.0,
        label_rule=f"{rejected.source} label '{rejected.label}' dropped ({rejected.reason}): "
        + (f"classifier '{label}'" if best else "unnamed depth object"),
        box_px=_union_box(obj.depth),
        rgb_position_camera_m=None,
        bottom_height_m=_lowest([p.obj.bottom_height_m for p in obj.depth], float("nan")),
        support_height_m=float("nan"),
        rgb=None,
        duplicates=[],
        rejected_labels=[*obj.rejected_labels, rejected],
    )


def fuse(
    localized: list[LocalizedDetection],
    named: list[NamedDepthObject],
    config: FusionConfig | None = None,
    floor: FloorPlane | None = None,
    min_size_m: dict[str, float] | None = None,
    depth: DepthConfig | None = None,
) -> list[FusedObject]:
    """Merge the two paths' results into one list of physical objects:
    :func:`associate`, then :func:`build_fused`.

    Parameters
    ----------
    localized : RGB detections placed in 3D
    named : depth objects with their classifier labels
    config : FusionConfig
    floor : FloorPlane or None
        For the size of a union of pieces (None: the largest piece's size).
    min_size_m : dict of category to metres, or None
        The naming stage's minimum sizes (default ``MIN_SIZE_M``), for the extent pass.
    depth : DepthConfig or None
        The depth noise model, for the grouping of depth-only pieces (None: defaults).
    """
    cfg = config or FusionConfig()
    association = associate(localized, [n.obj for n in named], cfg, min_size_m)
    return build_fused(association, named, cfg, floor, depth=depth)
