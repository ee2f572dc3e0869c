"""The JSON output of ``fallguard detect`` (schema id ``fallguard.detections``).

Documented field by field in ``docs/schema.md``; a JSON Schema (draft 2020-12) is in
``docs/fallguard.detections.schema.json``. Units: metres, pixels, seconds, degrees;
frames: ``position_camera`` in the REP-103 optical frame of the camera, ``position_world``
in the z-up world frame (null when the pose is unknown). Non-finite numbers are null.
The typed fields of :class:`~fallguard.vocab.hazard.Hazard` map to the document's keys
(``box_px`` to ``bbox``, ``position_camera_m`` to ``position_camera``, the
:class:`~fallguard.vocab.hazard.HazardEvidence` to ``details``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fallguard.depth.types import FloorNoise, FloorPlane
from fallguard.errors import InputError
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

SCHEMA_ID = "fallguard.detections"
SCHEMA_VERSION = "1.2"


def _num(v: Any, digits: int = 4) -> float | None:
    if v is None:
        return None
    f = float(v)
    # f - f is 0.0 exactly for a finite f, NaN for inf and NaN (math.isfinite without the
    # call: every number of every frame's document passes here).
    return round(f, digits) if f - f == 0.0 else None


def _vec(v: Any, digits: int = 4) -> list[float | None] | None:
    if v is None:
        return None
    # As _num per element, inlined.
    return [None if x is None or (f := float(x)) - f != 0.0 else round(f, digits) for x in v]


def _jsonable(v: Any) -> Any:
    """Plain JSON values (numpy scalars and arrays, tuples, nested dicts)."""
    # The plain types first (most values; a robot node encodes every frame).
    t = type(v)
    if t is float:
        return round(v, 6) if v - v == 0.0 else None
    if t is str or t is int or t is bool or v is None:
        return v
    if t is tuple or t is list:
        return [
            (round(x, 6) if x - x == 0.0 else None) if type(x) is float else _jsonable(x) for x in v
        ]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return [_jsonable(x) for x in v.tolist()]
    if isinstance(v, bool | np.bool_):
        return bool(v)
    if isinstance(v, int | np.integer):
        return int(v)
    if isinstance(v, float | np.floating):
        return _num(v, 6)
    if isinstance(v, Severity):
        return v.value
    return v if v is None or isinstance(v, str) else str(v)


def evidence_to_json(ev: HazardEvidence) -> dict[str, Any]:
    """A hazard's ``details``: the always-present keys, then those of the RGB path
    (``localization``, ``detector_label``, ``detector_score``) and of the depth path
    (``depth_ids``, ``classifier_labels``, ``classifier_guess``) when it saw the object,
    ``rejected_labels`` when a label was refuted, ``parts`` for a pile, ``person`` when
    the pose model found a person on it."""
    j = _jsonable  # each value as the whole dict would convert it, in one pass
    out: dict[str, Any] = {
        "rule": j(ev.rule),
        "label_rule": j(ev.label_rule),
        "top_height_m": j(ev.top_height_m),
        "support_height_m": j(ev.support_height_m),
        "position_camera_rgb": j(ev.position_camera_rgb_m),
        "position_camera_depth": j(ev.position_camera_depth_m),
        "min_detectable_height_m": j(ev.min_detectable_height_m),
    }
    optional = (
        ("localization", ev.localization),
        ("detector_label", ev.detector_label),
        ("detector_score", ev.detector_score),
        ("depth_ids", ev.depth_ids),
        (
            "classifier_labels",
            None if ev.classifier_labels is None else [vars(c) for c in ev.classifier_labels],
        ),
        ("classifier_guess", None if ev.classifier_guess is None else vars(ev.classifier_guess)),
        ("rejected_labels", [vars(r) for r in ev.rejected_labels] or None),
        ("parts", list(ev.parts) or None),
        ("name_from_thing", ev.name_from_thing),
        ("person", None if ev.person is None else person_to_json(ev.person)),
    )
    for key, value in optional:
        if value is not None:
            out[key] = j(value)
    return out


def person_to_json(p: PersonEvidence) -> dict[str, Any]:
    """The ``details.person`` object: posture, certainty, the keypoints."""
    return {
        "posture": p.posture,
        "certain": p.certain,
        "placed_from": p.placed_from,
        "score": p.score,
        "rotation_deg": p.rotation_deg,
        "reason": p.reason,
        "keypoints": [
            {
                "name": k.name,
                "score": k.score,
                "px": list(k.px),
                "position_camera": k.position_camera_m,
                "height_above_floor_m": k.height_above_floor_m,
            }
            for k in p.keypoints
        ],
    }


def person_from_json(d: dict[str, Any]) -> PersonEvidence:
    """Inverse of :func:`person_to_json`."""

    def opt_vec(v: Any) -> tuple[float, float, float] | None:
        return None if v is None else tuple(float(x) for x in v)  # type: ignore[return-value]

    return PersonEvidence(
        posture=str(d["posture"]),
        certain=bool(d["certain"]),
        placed_from=str(d["placed_from"]),
        score=float(d["score"]),
        rotation_deg=float(d["rotation_deg"]),
        reason=str(d["reason"]),
        keypoints=tuple(
            PersonKeypoint(
                name=str(k["name"]),
                score=float(k["score"]),
                px=(float(k["px"][0]), float(k["px"][1])),
                position_camera_m=opt_vec(k.get("position_camera")),
                height_above_floor_m=None
                if k.get("height_above_floor_m") is None
                else float(k["height_above_floor_m"]),
            )
            for k in d.get("keypoints") or ()
        ),
    )


def evidence_from_json(d: dict[str, Any]) -> HazardEvidence:
    """Inverse of :func:`evidence_to_json` (unknown keys are ignored)."""

    def vec(v: Any) -> tuple[float, float, float] | None:
        return None if v is None else tuple(float(x) for x in v)  # type: ignore[return-value]

    def opt(v: Any, kind: type) -> Any:
        return None if v is None else kind(v)

    labels = d.get("classifier_labels")
    guess = d.get("classifier_guess")
    rejected = tuple(
        RejectedLabel(str(r["label"]), str(r["category"]), str(r["source"]), str(r["reason"]))
        for r in d.get("rejected_labels") or ()
    )
    return HazardEvidence(
        rule=str(d.get("rule", "")),
        label_rule=str(d.get("label_rule", "")),
        top_height_m=opt(d.get("top_height_m"), float),
        support_height_m=opt(d.get("support_height_m"), float),
        position_camera_rgb_m=vec(d.get("position_camera_rgb")),
        position_camera_depth_m=vec(d.get("position_camera_depth")),
        min_detectable_height_m=opt(d.get("min_detectable_height_m"), float),
        localization=opt(d.get("localization"), str),
        detector_label=opt(d.get("detector_label"), str),
        detector_score=opt(d.get("detector_score"), float),
        depth_ids=None if d.get("depth_ids") is None else tuple(int(i) for i in d["depth_ids"]),
        classifier_labels=None
        if labels is None
        else tuple(
            ClassifierLabel(str(c["label"]), str(c["wordnet_id"]), float(c["probability"]))
            for c in labels
        ),
        name_from_thing=opt(d.get("name_from_thing"), int),
        classifier_guess=None
        if guess is None
        else ClassifierGuess(
            str(guess["label"]), str(guess["category"]), float(guess["probability"])
        ),
        rejected_labels=rejected,
        parts=tuple(str(p) for p in d.get("parts") or ()),
        person=None if d.get("person") is None else person_from_json(d["person"]),
    )


def hazard_to_json(h: Hazard) -> dict[str, Any]:
    """One hazard (or ruled-out object) as a JSON object."""
    return {
        "id": int(h.id),
        "label": h.label,
        "category": h.category,
        "severity": h.severity.value,
        "reason": h.reason,
        "sources": list(h.sources),
        "score": _num(h.score),
        "bbox": _vec(h.box_px, 1),
        "position_camera": _vec(h.position_camera_m),
        "position_world": _vec(h.position_world_m),
        "height_above_floor_m": _num(h.height_above_floor_m),
        "size_m": _vec(h.size_m),
        "details": evidence_to_json(h.evidence),
    }


def hazard_from_json(d: dict[str, Any]) -> Hazard:
    """Inverse of :func:`hazard_to_json` (numbers as rounded there)."""

    def tup(v: Any) -> tuple[float, ...] | None:
        return None if v is None else tuple(float("nan") if x is None else float(x) for x in v)

    try:
        return Hazard(
            id=int(d["id"]),
            label=str(d["label"]),
            category=str(d["category"]),
            severity=Severity(d["severity"]),
            reason=str(d["reason"]),
            sources=tuple(d["sources"]),
            score=float(d["score"]) if d["score"] is not None else float("nan"),
            box_px=tup(d["bbox"]),  # type: ignore[arg-type]
            position_camera_m=tup(d["position_camera"]),  # type: ignore[arg-type]
            position_world_m=tup(d["position_world"]),  # type: ignore[arg-type]
            height_above_floor_m=None
            if d["height_above_floor_m"] is None
            else float(d["height_above_floor_m"]),
            size_m=tup(d["size_m"]),  # type: ignore[arg-type]
            evidence=evidence_from_json(dict(d.get("details") or {})),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError("detections JSON", f"bad hazard entry ({exc!r})") from None


def floor_to_json(floor: FloorPlane) -> dict[str, Any]:
    return {
        "found": bool(floor.found),
        "normal_camera": _vec(floor.normal_camera, 6) if floor.found else None,
        "offset_camera_m": _num(floor.offset_camera_m, 5) if floor.found else None,
        "inlier_ratio": _num(floor.inlier_ratio),
        "camera_height_m": _num(floor.camera_height_m),
        "camera_pitch_deg": _num(floor.camera_pitch_deg, 3),
        "reason": floor.reason,
        "noise": None if floor.noise is None else noise_to_json(floor.noise, floor),
        "support_not_floor": bool(floor.support_not_floor),
        "support_below_camera_m": _num(floor.support_below_camera_m),
    }


#: Depths (m) at which the floor section states the noise and the detectable height.
NOISE_TABLE_DEPTHS_M = (1.0, 2.0, 3.0, 4.0, 5.0)


def noise_to_json(noise: FloorNoise, floor: FloorPlane) -> dict[str, Any]:
    """The floor's measured depth noise: the model, what it rests on, and a table of
    ``sigma_z`` and the minimum detectable height at ``NOISE_TABLE_DEPTHS_M``."""
    return {
        "sensor": noise.sensor,
        "sigma0_m": _num(noise.sigma0_m, 6),
        "sigma2_per_m": _num(noise.sigma2_per_m, 6),
        "floor_samples": int(noise.floor_samples),
        "prior_sigma0_m": _num(noise.prior_sigma0_m, 6),
        "prior_sigma2_per_m": _num(noise.prior_sigma2_per_m, 6),
        "disparity_step_per_m": _num(noise.disparity_step_per_m, 6),
        "detect_k_sigma": _num(noise.detect_k_sigma),
        "min_object_height_m": _num(noise.min_object_height_m),
        "bias_bin_m": _num(noise.bias_bin_m),
        "floor_bias_m": [_num(v, 4) for v in noise.floor_bias_m],
        "at_depth": [
            {
                "depth_m": z,
                "sigma_z_m": _num(noise.sigma_z_m(z), 5),
                "min_detectable_height_m": _num(floor.min_detectable_height_m(z), 4),
            }
            for z in NOISE_TABLE_DEPTHS_M
        ],
    }


def noise_from_json(d: dict[str, Any]) -> FloorNoise:
    """Inverse of :func:`noise_to_json` (the table is derived, not read)."""
    return FloorNoise(
        sensor=str(d["sensor"]),
        sigma0_m=float(d["sigma0_m"]),
        sigma2_per_m=float(d["sigma2_per_m"]),
        floor_samples=int(d["floor_samples"]),
        prior_sigma0_m=float(d["prior_sigma0_m"]),
        prior_sigma2_per_m=float(d["prior_sigma2_per_m"]),
        disparity_step_per_m=float(d["disparity_step_per_m"]),
        detect_k_sigma=float(d["detect_k_sigma"]),
        min_object_height_m=float(d["min_object_height_m"]),
        bias_bin_m=float(d.get("bias_bin_m") or 0.5),
        floor_bias_m=tuple(float(v) for v in d.get("floor_bias_m") or ()),
    )


def floor_from_json(d: dict[str, Any]) -> FloorPlane:
    if not d.get("found"):
        if d.get("support_not_floor"):
            below = d.get("support_below_camera_m")
            return FloorPlane.not_floor(
                str(d.get("reason", "")), float("nan") if below is None else float(below)
            )
        return FloorPlane.none(str(d.get("reason", "")))
    return FloorPlane(
        True,
        np.asarray(d["normal_camera"], dtype=np.float64),
        float(d["offset_camera_m"]),
        inlier_ratio=float(d.get("inlier_ratio") or 0.0),
        camera_height_m=float(d.get("camera_height_m") or float("nan")),
        camera_pitch_deg=float(d.get("camera_pitch_deg") or float("nan")),
        reason=str(d.get("reason", "")),
        noise=None if d.get("noise") is None else noise_from_json(d["noise"]),
    )


def detections_to_json(
    frame_id: str,
    timestamp_s: float,
    floor: FloorPlane,
    hazards: list[Hazard],
    ruled_out: list[Hazard],
    warnings: list[str],
    timings_ms: dict[str, float] | None = None,
    image_size_px: tuple[int, int] | None = None,
) -> dict[str, Any]:
    """The whole document of one frame."""
    out: dict[str, Any] = {
        "schema": SCHEMA_ID,
        "version": SCHEMA_VERSION,
        "frame_id": frame_id,
        "timestamp_s": _num(timestamp_s, 6),
        "image_size": None if image_size_px is None else [int(v) for v in image_size_px],
        "floor": floor_to_json(floor),
        "hazards": [hazard_to_json(h) for h in hazards],
        "ruled_out": [hazard_to_json(h) for h in ruled_out],
        "warnings": list(warnings),
        "timings_ms": {k: _num(v, 2) for k, v in (timings_ms or {}).items()},
    }
    return out


def parse_detections(doc: dict[str, Any]) -> dict[str, Any]:
    """Check a document's schema id and version and parse its hazards.

    Returns a dict with ``frame_id``, ``timestamp_s``, ``floor`` (FloorPlane),
    ``hazards`` and ``ruled_out`` (lists of Hazard) and ``warnings``.
    """
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA_ID:
        raise InputError("detections JSON", f"not a {SCHEMA_ID} document")
    major = str(doc.get("version", "")).split(".")[0]
    if major != SCHEMA_VERSION.split(".")[0]:
        raise InputError("detections JSON", f"unsupported version {doc.get('version')!r}")
    return {
        "frame_id": doc.get("frame_id", ""),
        "timestamp_s": float(doc.get("timestamp_s") or 0.0),
        "floor": floor_from_json(doc["floor"]),
        "hazards": [hazard_from_json(h) for h in doc.get("hazards", [])],
        "ruled_out": [hazard_from_json(h) for h in doc.get("ruled_out", [])],
        "warnings": list(doc.get("warnings", [])),
    }
