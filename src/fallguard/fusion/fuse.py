"""Fusion: merge RGB-path and depth-path results that are the same physical object.

Matching
--------
A depth object and an RGB detection are the same object when their pixel boxes
overlap (intersection over the *smaller* box >= ``min_box_overlap``: the depth box
misses the part of the object inside the floor margin, and the RGB box holds some
floor, so plain IoU understates the match) and their 3D positions are within
``max_distance_m`` (RGB: segmented box-centre position; depth: centroid). When the RGB
detection has no 3D position, the box overlap alone decides, with the stricter
``min_box_overlap_no_3d``. Each depth object joins its best RGB detection (highest
overlap); one detection may absorb several depth pieces of the same object (a cat
split at its legs). Before matching, RGB detections of different classes on the same
object (IoU >= ``duplicate_iou``, left by per-class NMS) are reduced to the best one.

Label rule (the better-supported label)
---------------------------------------
- If the detector's and the classifier's labels fall in the same ontology category,
  the merged object takes the detector's label (a COCO label names the whole object
  from a box around all of it; the classifier saw a 3x crop with context), and the
  score is the larger of the two.
- If they disagree, the label with the higher confidence wins: detector score
  against the classifier's summed category probability times ``classifier_weight``.
- A depth object that was not classified leaves the detector's label.
The rule applied is written to ``label_rule`` so every verdict can be explained.

Geometry of a merged object: the depth centroid (measured from the object's own points)
is its position, the depth extent its size and the depth bottom its height above the
floor; the RGB box (the whole visible object) is its box. Both positions are kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fallguard.depth.naming import NamedDepthObject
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
    max_distance_m : float
        Largest 3D distance between the two positions of one object.
    duplicate_iou : float
        RGB boxes overlapping by this IoU are the same object (different classes).
    classifier_weight : float
        Weight of the classifier's confidence against the detector's in label conflicts.
    """

    min_box_overlap: float = 0.3
    min_box_overlap_no_3d: float = 0.6
    max_distance_m: float = 0.35
    duplicate_iou: float = 0.7
    classifier_weight: float = 1.0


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


def _same_object(rgb: LocalizedDetection, dep: NamedDepthObject, cfg: FusionConfig) -> float:
    """Box overlap when the two are the same object by the matching rule, else -1."""
    overlap = box_overlap_min(rgb.detection.box_px, tuple(float(v) for v in dep.obj.bbox_px))
    if rgb.position_camera_m is None:
        return overlap if overlap >= cfg.min_box_overlap_no_3d else -1.0
    dist = float(np.linalg.norm(rgb.position_camera_m - dep.obj.centroid_camera_m))
    if overlap >= cfg.min_box_overlap and dist <= cfg.max_distance_m:
        return overlap
    return -1.0


def _label(rgb: LocalizedDetection, parts: list[NamedDepthObject], cfg: FusionConfig):
    det = rgb.detection
    rgb_cat = category_of(det.class_name)
    named = [p for p in parts if p.labels]
    if not named:
        return det.class_name, rgb_cat, det.score, "detector label (depth object not classified)"
    best = max(named, key=lambda p: p.obj.n_points)  # the largest piece speaks for the object
    if best.category == rgb_cat:
        return (
            det.class_name,
            rgb_cat,
            max(det.score, best.score),
            f"detector '{det.class_name}' and classifier '{best.label}' agree on {rgb_cat}",
        )
    cls_conf = best.score * cfg.classifier_weight
    if det.score >= cls_conf:
        return (
            det.class_name,
            rgb_cat,
            det.score,
            f"detector '{det.class_name}' {det.score:.2f} >= classifier '{best.label}' "
            f"{best.category} {cls_conf:.2f}",
        )
    return (
        best.label,
        best.category,
        best.score,
        f"classifier '{best.label}' {best.category} {cls_conf:.2f} > detector "
        f"'{det.class_name}' {det.score:.2f}",
    )


def _nanq(v: float | None) -> float:
    return float("nan") if v is None else float(v)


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
    for dep in named:
        scores = [_same_object(r, dep, cfg) for r in rgb_kept]
        best = int(np.argmax(scores)) if scores else -1
        if best >= 0 and scores[best] >= 0:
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
        rule = (
            f"classifier top-{len(dep.labels)} vote for {dep.category}"
            if dep.labels
            else f"unnamed depth object ({dep.note or 'not classified'})"
        )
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
