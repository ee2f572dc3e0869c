"""Fusion of the person stage: the pose model's people become (or join) fused objects.

A person found on a detector's person box (an RGB finding) attaches to the fused object
built from that detection (or from the detection it was dropped as a duplicate of).

A person found on depth objects (a depth finding: a body on the floor that the detector
did not box) makes one fused object of every fused object holding one of its depth
pieces, and of the person boxes overlapping it (intersection over the smaller box >=
``FusionConfig.min_box_overlap``): one body, category and label ``person``, sources
including ``"pose"``. A detection of another class among them (a "bed" box on a lying
body) is kept as a dropped duplicate. When two findings meet on one object, the one with
the higher mean keypoint confidence is kept.

Either way, the depth-only objects that are pieces of the same body (a leg or an arm the
depth segmentation cut off: its box overlaps the person's by ``min_box_overlap`` and its
centroid is within ``max_distance_m`` of one of the person's keypoints in 3D) join the
person, so that no part of a person is reported as a thing. For a person lying or sitting
on the floor, a piece holding one of its confident keypoints in its box and within a leg's
length of a placed keypoint joins as well (a lying body's legs beyond the pose crop). A
detector's person box, with or without a finding (the pose model rarely scores a body cut
at the knees by the image's top edge), also takes the upright depth-only pieces in it: a
standing person's legs (``FusionConfig.person_piece_min_upright``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from fallguard.boxes import box_overlap_min
from fallguard.depth.types import DepthObject, FloorPlane
from fallguard.fusion.fuse import (
    FusedObject,
    FusionConfig,
    _extent_distance_m,
    _fused_object,
    _Label,
    _merged_geometry,
)
from fallguard.models.types import Detection2D
from fallguard.person import PersonFinding

PERSON = "person"  # the label and the category of a person
POSE = "pose"  # the source of the person stage


def _better(a: PersonFinding | None, b: PersonFinding) -> PersonFinding:
    return b if a is None or b.score > a.score else a


def _upright_leg(obj: FusedObject, person: FusedObject, cfg: FusionConfig) -> bool:
    """Whether the depth-only ``obj`` is an upright piece of the detector's ``person``
    (``FusionConfig.person_piece_min_upright``): in its box, tall and thin, and within the
    person's extent of its position."""
    if obj.size_m is None or obj.position_camera_m is None or person.rgb is None:
        return False
    if person.rgb.position_camera_m is None:
        return False
    length, width, height = (float(v) for v in np.asarray(obj.size_m, dtype=np.float64)[:3])
    if not height >= cfg.person_piece_min_upright * max(length, width):
        return False
    reach = _extent_distance_m(person.rgb, cfg)
    dist = float(np.linalg.norm(obj.position_camera_m - person.rgb.position_camera_m))
    return dist <= reach


def _label_rule(finding: PersonFinding) -> str:
    c = finding.candidate
    on = "person box" if c.source == "rgb" else f"{len(c.members)} depth object(s)"
    return (
        f"pose model: a person on the {on} (mean keypoint confidence {finding.score:.2f}, "
        f"crop turned {finding.rotation_deg:.0f} deg)"
    )


def _with_source(sources: tuple[str, ...]) -> tuple[str, ...]:
    return sources if POSE in sources else (*sources, POSE)


def _on_detection(obj: FusedObject, finding: PersonFinding) -> FusedObject:
    """``obj`` (built from the finding's person box) as the person the finding found."""
    person = _better(obj.person, finding)
    return replace(
        obj,
        label=PERSON,
        category=PERSON,
        label_rule=_label_rule(person) if obj.category != PERSON else obj.label_rule,
        sources=_with_source(obj.sources),
        person=person,
    )


def _holds_detection(obj: FusedObject, det: Detection2D) -> bool:
    dets = ([obj.rgb] if obj.rgb is not None else []) + obj.duplicates
    return any(d.detection is det for d in dets)


def _merged_person(
    objs: list[FusedObject], finding: PersonFinding | None, floor: FloorPlane | None
) -> FusedObject:
    """One person object of the fused objects ``objs`` that a depth finding spans (None:
    a detector's person with pieces of its body)."""
    dets = [o.rgb for o in objs if o.rgb is not None]
    persons = [d for d in dets if d.detection.class_name == PERSON]
    rgb = max(persons, key=lambda d: d.detection.score) if persons else None
    parts = [p for o in objs for p in o.depth]
    person = finding
    for o in objs:
        if o.person is not None:
            person = _better(person, o.person)
    scores = [d.detection.score for d in persons] + ([finding.score] if finding else [])
    if person is not None:
        rule = _label_rule(person)
    else:
        rule = next((o.label_rule for o in objs if rgb is not None and o.rgb is rgb), PERSON)
    label = _Label(PERSON, PERSON, max(scores), rule)
    merged = _fused_object(rgb, parts, label, _merged_geometry(rgb, parts, floor))
    boxes = np.array([o.box_px for o in objs], dtype=np.float64)
    return replace(
        merged,
        sources=merged.sources if person is None else _with_source(merged.sources),
        box_px=(
            float(boxes[:, 0].min()),
            float(boxes[:, 1].min()),
            float(boxes[:, 2].max()),
            float(boxes[:, 3].max()),
        ),
        duplicates=[d for o in objs for d in o.duplicates] + [d for d in dets if d is not rgb],
        rejected_labels=[r for o in objs for r in o.rejected_labels],
        person=person,
    )


def _near_keypoints(obj: FusedObject, finding: PersonFinding, max_distance_m: float) -> bool:
    """Whether ``obj``'s position is within ``max_distance_m`` of a placed keypoint."""
    kp = finding.keypoints_camera_m[np.isfinite(finding.keypoints_camera_m).all(axis=1)]
    if obj.position_camera_m is None or not len(kp):
        return False
    return float(np.min(np.linalg.norm(kp - obj.position_camera_m, axis=1))) <= max_distance_m


def _under_keypoint(obj: FusedObject, finding: PersonFinding, cfg: FusionConfig) -> bool:
    """Whether the depth-only ``obj`` is a limb of ``finding``, a person on the floor: one of
    its confident keypoints in ``obj``'s box, ``obj`` within a leg's length of a placed one
    (``FusionConfig.person_piece_keypoint_score``, ``person_piece_max_limb_m``)."""
    if not finding.on_floor:
        return False
    x0, y0, x1, y1 = obj.box_px
    kp = finding.keypoints_px[finding.keypoint_scores >= cfg.person_piece_keypoint_score]
    inside = (kp[:, 0] >= x0) & (kp[:, 0] <= x1) & (kp[:, 1] >= y0) & (kp[:, 1] <= y1)
    return bool(inside.any()) and _near_keypoints(obj, finding, cfg.person_piece_max_limb_m)


def _with_body_pieces(
    out: list[FusedObject], k: int, cfg: FusionConfig, floor: FloorPlane | None
) -> list[FusedObject]:
    """``out`` with the depth-only pieces of the person ``out[k]``'s body joined to it:
    near the pose model's keypoints, upright legs of a detector's person box, or limbs
    under the keypoints of a person on the floor."""
    person = out[k]
    finding = person.person
    pieces = [
        j
        for j, o in enumerate(out)
        if j != k
        and o.rgb is None
        and o.person is None
        and o.depth
        and (
            (
                box_overlap_min(o.box_px, person.box_px) >= cfg.min_box_overlap
                and (
                    (finding is not None and _near_keypoints(o, finding, cfg.max_distance_m))
                    or _upright_leg(o, person, cfg)
                )
            )
            or (finding is not None and _under_keypoint(o, finding, cfg))
        )
    ]
    return _replace_by_person(out, [k, *pieces], person.person, floor) if pieces else out


def _replace_by_person(
    out: list[FusedObject], ks: list[int], finding: PersonFinding | None, floor: FloorPlane | None
) -> list[FusedObject]:
    """``out`` with the objects ``ks`` made into one person, in the place of the first."""
    first = min(ks)
    merged = _merged_person([out[j] for j in sorted(ks)], finding, floor)
    return [merged if j == first else o for j, o in enumerate(out) if j == first or j not in ks]


def attach_people(
    fused: list[FusedObject],
    people: Sequence[PersonFinding],
    objects: Sequence[DepthObject],
    detections: Sequence[Detection2D],
    config: FusionConfig | None = None,
    floor: FloorPlane | None = None,
) -> list[FusedObject]:
    """The fused objects with the people of the person stage (see the module doc).

    Parameters
    ----------
    fused : from `fallguard.fusion.fuse.build_fused`
    people : from `fallguard.person.find_people`
    objects, detections : the depth objects and detections the candidates index
        (``PersonCandidate.members``, ``PersonCandidate.index``)
    config : its ``min_box_overlap`` joins a person box to a depth finding
    floor : for the size of a merged person (None: the largest piece's size)

    Returns
    -------
    list of FusedObject, ids renumbered from 1 in order (a merged person takes the place of
    the first object it was made of).
    """
    if not people and not any(d.class_name == PERSON for d in detections):
        return fused
    cfg = config or FusionConfig()
    out = list(fused)
    for f in (p for p in people if p.candidate.source == "rgb"):
        det = detections[f.candidate.index]
        k = next((k for k, o in enumerate(out) if _holds_detection(o, det)), None)
        if k is not None:
            out[k] = _on_detection(out[k], f)
            out = _with_body_pieces(out, k, cfg, floor)
    for f in (p for p in people if p.candidate.source == "depth"):
        pieces = [objects[m] for m in f.candidate.members]
        ks = [
            k
            for k, o in enumerate(out)
            if any(any(d.obj is p for p in pieces) for d in o.depth)
            or (
                o.rgb is not None
                and o.rgb.detection.class_name == PERSON
                and box_overlap_min(o.rgb.detection.box_px, f.candidate.box_px)
                >= cfg.min_box_overlap
            )
        ]
        if not ks:
            continue
        out = _replace_by_person(out, ks, f, floor)
        out = _with_body_pieces(out, ks[0], cfg, floor)
    for det in (d for d in detections if d.class_name == PERSON):
        k = next((k for k, o in enumerate(out) if _holds_detection(o, det)), None)
        if k is not None and out[k].category == PERSON and out[k].person is None:
            out = _with_body_pieces(out, k, cfg, floor)
    for k, o in enumerate(out, start=1):
        o.id = k
    return out
