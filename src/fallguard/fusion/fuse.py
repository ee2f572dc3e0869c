"""Fusion: merge RGB-path and depth-path results that are the same physical object.

Matching
--------
A depth object and an RGB detection are the same object when their pixel boxes
overlap (intersection over the *smaller* box >= ``min_box_overlap``: the depth box
misses the part of the object inside the floor margin, and the RGB box holds some
floor, so plain IoU understates the match) and their 3D positions are within
``max_distance_m`` (RGB: segmented box-centre position; depth: centroid), or, for the
``extent_categories`` (none by default; e.g. furniture), of the object's size
(``extent_distance_factor`` times its larger box side). When the RGB detection has no
3D position, the box overlap alone decides, with the stricter ``min_box_overlap_no_3d``.
A depth piece whose box is much smaller than the detection's (below ``min_area_ratio``
of its area) is not part of it. Each depth object joins its best RGB detection (highest
overlap, weighted by 3D closeness); one detection may absorb several depth pieces of
the same object (a cat split at its legs, a chair's seat and wheels). Before matching,
RGB detections of different classes on the same object (IoU >= ``duplicate_iou``, left
by per-class NMS) are reduced to the best one.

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

Geometry of a merged object: the depth centroid (measured from the object's own points)
is its position, the depth extent its size and the depth bottom its height above the
floor; the RGB box (the whole visible object) is its box. Both positions are kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fallguard.depth.naming import UNNAMED, NamedDepthObject
from fallguard.hazards.ontology import category_of
from fallguard.rgb.localize import LocalizedDetection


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
        Largest 3D distance between the two positions of one object ...
    extent_distance_factor : float
        ... or, for the ``extent_categories`` (furniture), this fraction of its larger box
        side in metres.
    extent_categories : tuple of str
        Ontology categories of big multi-part objects, e.g. ("furniture",). Empty by
        default: on 20 simulated clutter scenes it let wrongly detected furniture swallow
        2 of 158 objects (recall 0.829 -> 0.816), while on the real TUM office frame it
        merges chair wheels and bases into their chairs instead of reporting them.
    duplicate_iou : float
        RGB boxes overlapping by this IoU are the same object (different classes).
    classifier_override_probability : float
        Least summed category probability with which the classifier's label replaces a
        disagreeing detector label (it must also beat the detector's score).
    """

    min_box_overlap: float = 0.3
    min_box_overlap_no_3d: float = 0.6
    min_area_ratio: float = 0.1
    max_distance_m: float = 0.35
    extent_distance_factor: float = 0.6
    extent_categories: tuple[str, ...] = ()
    duplicate_iou: float = 0.7
    classifier_override_probability: float = 0.6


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
    bbox_px : (x0, y0, x1, y1)
    position_camera_m, position_world_m : ndarray (3,) or None
    rgb_position_camera_m, depth_position_camera_m : ndarray (3,) or None
    bottom_height_m, top_height_m : float (NaN unknown)
        Above the floor.
    size_m : ndarray (3,) or None
    rgb : LocalizedDetection or None
    depth : list of NamedDepthObject
    duplicates : list of LocalizedDetection
        Weaker RGB detections of other classes on the same object, dropped.
    """

    id: int
    sources: tuple[str, ...]
    label: str
    category: str
    score: float
    label_rule: str
    bbox_px: tuple[float, float, float, float]
    position_camera_m: np.ndarray | None
    position_world_m: np.ndarray | None
    rgb_position_camera_m: np.ndarray | None = None
    depth_position_camera_m: np.ndarray | None = None
    bottom_height_m: float = float("nan")
    top_height_m: float = float("nan")
    size_m: np.ndarray | None = None
    rgb: LocalizedDetection | None = None
    depth: list[NamedDepthObject] = field(default_factory=list)
    duplicates: list[LocalizedDetection] = field(default_factory=list)

    @property
    def footprint_world_xy_m(self) -> np.ndarray | None:
        """World (x, y) of the depth pieces' points, (N, 2), when the pipeline stored them
        in ``DepthObject.extra["points_world_xy_m"]``; None otherwise."""
        pts = [d.obj.extra.get("points_world_xy_m") for d in self.depth]
        pts = [np.asarray(p) for p in pts if p is not None]
        return np.concatenate(pts, axis=0) if pts else None

    @property
    def mask(self) -> np.ndarray | None:
        """Union of the depth pieces' pixel masks, or None for an RGB-only object."""
        if not self.depth:
            return None
        out = self.depth[0].obj.mask.copy()
        for d in self.depth[1:]:
            out |= d.obj.mask
        return out


def box_iou(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """Intersection over union of two (x0, y0, x1, y1) boxes."""
    inter = _intersection(a, b)
    union = _area(a) + _area(b) - inter
    return inter / union if union > 0 else 0.0


def box_overlap_min(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """Intersection over the smaller box's area."""
    small = min(_area(a), _area(b))
    return _intersection(a, b) / small if small > 0 else 0.0


def _area(a: tuple[float, ...]) -> float:
    return max(0.0, a[2] - a[0]) * max(0.0, a[3] - a[1])


def _intersection(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    return max(0.0, w) * max(0.0, h)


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


def _allowed_distance_m(rgb: LocalizedDetection, cfg: FusionConfig) -> float:
    """3D distance within which a depth piece can belong to this detection: the fixed
    ``max_distance_m``, or for big multi-part objects (furniture: a chair's wheels are far
    from the point at its box centre) ``extent_distance_factor`` times its larger box side
    in metres. Other classes keep the fixed distance, so that a wrong image-filling box
    (an "aeroplane" over the whole floor) cannot swallow the objects inside it."""
    allowed = cfg.max_distance_m
    if rgb.size_m is not None and category_of(rgb.detection.class_name) in cfg.extent_categories:
        side = np.asarray(rgb.size_m[:2], dtype=np.float64)
        if np.isfinite(side).any():
            allowed = max(allowed, cfg.extent_distance_factor * float(np.nanmax(side)))
    return allowed


def _same_object(rgb: LocalizedDetection, dep: NamedDepthObject, cfg: FusionConfig) -> float:
    """Match score (> 0) when the two are the same object by the matching rule, else -1.

    The score is the box overlap weighted by 3D closeness, so a piece inside two boxes
    (a cat in front of a chair) joins the detection it is nearest to in 3D.
    """
    dep_box = tuple(float(v) for v in dep.obj.bbox_px)
    overlap = box_overlap_min(rgb.detection.box_px, dep_box)
    if _area(dep_box) < cfg.min_area_ratio * _area(rgb.detection.box_px):
        return -1.0  # a small piece in a big box is another object (or the box is wrong)
    if rgb.position_camera_m is None:
        return overlap if overlap >= cfg.min_box_overlap_no_3d else -1.0
    dist = float(np.linalg.norm(rgb.position_camera_m - dep.obj.centroid_camera_m))
    allowed = _allowed_distance_m(rgb, cfg)
    if overlap >= cfg.min_box_overlap and dist <= allowed:
        return overlap * (1.0 - 0.5 * dist / allowed)
    return -1.0


def _label(rgb: LocalizedDetection, parts: list[NamedDepthObject], cfg: FusionConfig):
    det = rgb.detection
    rgb_cat = category_of(det.class_name)
    named = [p for p in parts if p.labels]
    if not named:
        why = parts[0].note if parts else ""
        return det.class_name, rgb_cat, det.score, f"detector label ({why or 'no depth label'})"
    best = max(named, key=lambda p: p.obj.n_points)  # the largest piece speaks for the object
    if best.category == rgb_cat:
        return (
            det.class_name,
            rgb_cat,
            max(det.score, best.score),
            f"detector '{det.class_name}' and classifier '{best.label}' agree on {rgb_cat}",
        )
    if best.score >= cfg.classifier_override_probability and best.score > det.score:
        return (
            best.label,
            best.category,
            best.score,
            f"classifier '{best.label}' {best.category} {best.score:.2f} (>= "
            f"{cfg.classifier_override_probability}) overrides detector '{det.class_name}' "
            f"{det.score:.2f}",
        )
    return (
        det.class_name,
        rgb_cat,
        det.score,
        f"detector '{det.class_name}' {det.score:.2f} kept over classifier '{best.label}' "
        f"{best.category} {best.score:.2f} (< {cfg.classifier_override_probability} or "
        "below the detector)",
    )


def _nanq(v: float | None) -> float:
    return float("nan") if v is None else float(v)


def match_depth_objects(
    rgb_kept: list[LocalizedDetection], named: list[NamedDepthObject], cfg: FusionConfig
) -> list[int]:
    """Index into ``rgb_kept`` of the detection each depth object belongs to, or -1."""
    out = []
    for dep in named:
        scores = [_same_object(r, dep, cfg) for r in rgb_kept]
        best = int(np.argmax(scores)) if scores else -1
        out.append(best if best >= 0 and scores[best] >= 0 else -1)
    return out


def fuse(
    localized: list[LocalizedDetection],
    named: list[NamedDepthObject],
    config: FusionConfig | None = None,
) -> list[FusedObject]:
    """Merge the two paths' results into one list of physical objects.

    Parameters
    ----------
    localized : RGB detections placed in 3D
    named : depth objects with their classifier labels
    config : FusionConfig

    Returns
    -------
    list of FusedObject: merged ones and RGB-only ones in detection order, then
    depth-only ones in depth order; ids from 1.
    """
    cfg = config or FusionConfig()
    rgb_kept, dropped = dedupe_detections(localized, cfg.duplicate_iou)
    assigned: dict[int, list[NamedDepthObject]] = {i: [] for i in range(len(rgb_kept))}
    depth_only: list[NamedDepthObject] = []
    for dep, best in zip(named, match_depth_objects(rgb_kept, named, cfg), strict=True):
        if best >= 0:
            assigned[best].append(dep)
        else:
            depth_only.append(dep)

    out: list[FusedObject] = []
    for i, rgb in enumerate(rgb_kept):
        parts = assigned[i]
        label, cat, score, rule = _label(rgb, parts, cfg)
        if parts:
            main = max(parts, key=lambda p: p.obj.n_points)
            pts = np.array([p.obj.centroid_camera_m for p in parts])
            weights = np.array([p.obj.n_points for p in parts], dtype=np.float64)
            pos = (pts * weights[:, None]).sum(0) / weights.sum()
            world = None
            if all(p.obj.centroid_world_m is not None for p in parts):
                wpts = np.array([p.obj.centroid_world_m for p in parts])
                world = (wpts * weights[:, None]).sum(0) / weights.sum()
            elif rgb.position_world_m is not None:
                world = rgb.position_world_m
            out.append(
                FusedObject(
                    id=0,
                    sources=("rgb", "depth"),
                    label=label,
                    category=cat,
                    score=score,
                    label_rule=rule,
                    bbox_px=tuple(float(v) for v in rgb.detection.box_px),
                    position_camera_m=pos,
                    position_world_m=world,
                    rgb_position_camera_m=rgb.position_camera_m,
                    depth_position_camera_m=main.obj.centroid_camera_m,
                    bottom_height_m=min(p.obj.bottom_height_m for p in parts),
                    top_height_m=max(p.obj.top_height_m for p in parts),
                    size_m=np.asarray(main.obj.extent_m, dtype=np.float64),
                    rgb=rgb,
                    depth=parts,
                )
            )
        else:
            out.append(
                FusedObject(
                    id=0,
                    sources=("rgb",),
                    label=label,
                    category=cat,
                    score=score,
                    label_rule=rule,
                    bbox_px=tuple(float(v) for v in rgb.detection.box_px),
                    position_camera_m=rgb.position_camera_m,
                    position_world_m=rgb.position_world_m,
                    rgb_position_camera_m=rgb.position_camera_m,
                    bottom_height_m=_nanq(rgb.bottom_height_m),
                    top_height_m=_nanq(rgb.top_height_m),
                    size_m=rgb.size_m,
                    rgb=rgb,
                )
            )
    for dep in depth_only:
        o = dep.obj
        if dep.labels and dep.label == UNNAMED:
            rule = dep.note or "classifier unsure"
        elif dep.labels:
            rule = f"classifier top-{len(dep.labels)} vote for {dep.category}"
        else:
            rule = f"unnamed depth object ({dep.note or 'not classified'})"
        out.append(
            FusedObject(
                id=0,
                sources=("depth",),
                label=dep.label,
                category=dep.category,
                score=dep.score,
                label_rule=rule,
                bbox_px=tuple(float(v) for v in o.bbox_px),
                position_camera_m=np.asarray(o.centroid_camera_m, dtype=np.float64),
                position_world_m=None
                if o.centroid_world_m is None
                else np.asarray(o.centroid_world_m, dtype=np.float64),
                depth_position_camera_m=np.asarray(o.centroid_camera_m, dtype=np.float64),
                bottom_height_m=float(o.bottom_height_m),
                top_height_m=float(o.top_height_m),
                size_m=np.asarray(o.extent_m, dtype=np.float64),
                depth=[dep],
            )
        )
    for d, kept in dropped:
        out[rgb_kept.index(kept)].duplicates.append(d)
    for k, f in enumerate(out, start=1):
        f.id = k
    return out
