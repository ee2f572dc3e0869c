"""The fallguard.detections JSON: fields, round trip, bad documents."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from fallguard.depth.types import FloorPlane
from fallguard.errors import InputError
from fallguard.output.schema import (
    SCHEMA_ID,
    detections_to_json,
    evidence_from_json,
    evidence_to_json,
    hazard_to_json,
    parse_detections,
)
from fallguard.vocab.hazard import (
    ClassifierGuess,
    ClassifierLabel,
    Hazard,
    HazardEvidence,
    Severity,
)

REQUIRED = {
    "id",
    "label",
    "category",
    "severity",
    "reason",
    "sources",
    "score",
    "bbox",
    "position_camera",
    "position_world",
    "height_above_floor_m",
    "size_m",
}


def _hazards() -> tuple[list[Hazard], list[Hazard]]:
    cat = Hazard(
        1,
        "cat",
        "animal",
        Severity.MODERATE,
        "animal on the floor: it moves",
        ("rgb", "depth"),
        0.61,
        (125.0, 135.0, 266.0, 231.0),
        (-0.4, 0.31, 1.55),
        (1.32, 0.38, 0.2),
        0.0,
        (0.45, 0.25, 0.3),
        evidence=HazardEvidence(rule="category", depth_ids=(np.int64(2),)),
    )
    book = Hazard(
        2,
        "book",
        "book/paper",
        Severity.HIGH,
        "book/paper object on the floor",
        ("rgb",),
        0.47,
        (351.0, 268.0, 450.0, 325.0),
        (0.2, 0.6, 1.3),
        None,
        None,
        (0.3, 0.1, float("nan")),
    )
    cup = Hazard(
        3,
        "cup",
        "bottle/cup",
        Severity.NONE,
        "bottom 0.72 m above the floor",
        ("depth",),
        0.3,
        (10.0, 10.0, 40.0, 50.0),
        (0.0, 0.0, 2.0),
        (2.0, 0.0, 0.75),
        0.72,
        (0.08, 0.08, 0.1),
    )
    return [cat, book], [cup]


def _floor() -> FloorPlane:
    return FloorPlane(True, np.array([0.0, -0.77, -0.64]), 1.1, 0.4, 1.1, 40.0, reason="ransac")


def test_document_fields_and_json_serializable() -> None:
    hazards, ruled_out = _hazards()
    doc = detections_to_json("f1", 12.5, _floor(), hazards, ruled_out, ["no map"], {"total": 41.2})
    text = json.dumps(doc, allow_nan=False)  # strict JSON: NaN became null
    doc = json.loads(text)
    assert doc["schema"] == SCHEMA_ID and doc["version"].startswith("1.")
    assert doc["frame_id"] == "f1" and doc["timestamp_s"] == 12.5
    assert doc["floor"]["found"] and doc["floor"]["offset_camera_m"] == 1.1
    assert all(set(h) >= REQUIRED for h in doc["hazards"] + doc["ruled_out"])
    cat = doc["hazards"][0]
    assert cat["sources"] == ["rgb", "depth"] and cat["severity"] == "moderate"
    assert cat["bbox"] == [125.0, 135.0, 266.0, 231.0]
    assert cat["details"]["depth_ids"] == [2]
    book = doc["hazards"][1]
    assert book["position_world"] is None and book["size_m"][2] is None
    assert doc["ruled_out"][0]["reason"].startswith("bottom 0.72")
    assert doc["warnings"] == ["no map"]


def test_round_trip() -> None:
    hazards, ruled_out = _hazards()
    doc = json.loads(json.dumps(detections_to_json("f", 0.0, _floor(), hazards, ruled_out, [])))
    back = parse_detections(doc)
    assert [h.label for h in back["hazards"]] == ["cat", "book"]
    for a, b in zip(hazards + ruled_out, back["hazards"] + back["ruled_out"], strict=True):
        assert (a.id, a.label, a.category, a.severity, a.reason, a.sources) == (
            b.id,
            b.label,
            b.category,
            b.severity,
            b.reason,
            b.sources,
        )
        assert b.box_px == pytest.approx(a.box_px)
        assert (a.position_world_m is None) == (b.position_world_m is None)
        if a.position_world_m:
            assert b.position_world_m == pytest.approx(a.position_world_m)
        if a.size_m:
            assert all(
                (math.isnan(x) and math.isnan(y)) or x == pytest.approx(y)
                for x, y in zip(a.size_m, b.size_m, strict=True)
            )
    assert back["floor"].found and back["floor"].normal_camera == pytest.approx([0, -0.77, -0.64])


def test_no_floor_round_trip() -> None:
    doc = detections_to_json("f", 0.0, FloorPlane.none("all depth invalid"), [], [], [])
    assert doc["floor"] == {
        "found": False,
        "normal_camera": None,
        "offset_camera_m": None,
        "inlier_ratio": 0.0,
        "camera_height_m": None,
        "camera_pitch_deg": None,
        "reason": "all depth invalid",
        "support_not_floor": False,
        "support_below_camera_m": None,
        "noise": None,
    }
    assert not parse_detections(json.loads(json.dumps(doc)))["floor"].found


def test_not_the_floor_round_trip() -> None:
    floor = FloorPlane.not_floor("a plane 0.60 m below the camera: a table", 0.6)
    doc = detections_to_json("f", 0.0, floor, [], [], [])
    assert doc["floor"]["support_not_floor"] is True
    assert doc["floor"]["support_below_camera_m"] == 0.6
    back = parse_detections(json.loads(json.dumps(doc)))["floor"]
    assert not back.found and back.support_not_floor
    assert back.support_below_camera_m == 0.6 and back.reason == floor.reason


@pytest.mark.parametrize(
    ("doc", "problem"),
    [
        ({"schema": "other"}, "not a fallguard.detections document"),
        ({"schema": SCHEMA_ID, "version": "2.0"}, "unsupported version"),
        (
            {
                "schema": SCHEMA_ID,
                "version": "1.0",
                "floor": {"found": False},
                "hazards": [{"id": 1}],
            },
            "bad hazard entry",
        ),
    ],
)
def test_bad_documents(doc: dict, problem: str) -> None:
    with pytest.raises(InputError, match=problem):
        parse_detections(doc)


def test_documents_validate_against_the_json_schema() -> None:
    jsonschema = pytest.importorskip("jsonschema")
    from pathlib import Path

    schema = json.loads(
        (
            Path(__file__).resolve().parents[1] / "docs" / "fallguard.detections.schema.json"
        ).read_text()
    )
    hazards, ruled_out = _hazards()
    doc = json.loads(
        json.dumps(detections_to_json("f", 0.0, _floor(), hazards, ruled_out, ["w"], {"t": 1.0}))
    )
    jsonschema.validate(doc, schema)
    doc["hazards"][0]["severity"] = "deadly"
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(doc, schema)


ALWAYS = ["rule", "label_rule", "top_height_m", "support_height_m"]
ALWAYS += ["position_camera_rgb", "position_camera_depth", "min_detectable_height_m"]
RGB_KEYS = ["localization", "detector_label", "detector_score"]
DEPTH_KEYS = ["depth_ids", "classifier_labels"]


@pytest.mark.parametrize(
    ("evidence", "keys"),
    [
        (
            HazardEvidence(
                rule="category",
                label_rule="detector 'cat' and classifier 'tabby' agree on animal",
                top_height_m=0.3,
                position_camera_rgb_m=(0.1, 0.2, 1.5),
                position_camera_depth_m=(0.12, 0.21, 1.52),
                localization="double_threshold",
                detector_label="cat",
                detector_score=0.8,
                depth_ids=(2, 5),
                classifier_labels=(ClassifierLabel("tabby", "n02123045", 0.3),),
                classifier_guess=ClassifierGuess("tabby", "animal", 0.55),
            ),
            ALWAYS + RGB_KEYS + DEPTH_KEYS + ["classifier_guess"],
        ),
        (
            HazardEvidence(
                rule="category", localization="floor_ray", detector_label="book", detector_score=0.5
            ),
            ALWAYS + RGB_KEYS,
        ),
        (HazardEvidence(rule="map", depth_ids=(4,), classifier_labels=()), ALWAYS + DEPTH_KEYS),
    ],
)
def test_evidence_is_the_details_object_and_back(evidence: HazardEvidence, keys) -> None:
    details = json.loads(json.dumps(evidence_to_json(evidence), allow_nan=False))
    assert list(details) == keys
    assert evidence_from_json(details) == evidence


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (0.123456789, "0.123457"),
        (float("inf"), "null"),
        (float("-inf"), "null"),
        (float("nan"), "null"),
        (-0.0, "-0.0"),
        (np.float32(0.25), "0.25"),
        (np.float64(1e-9), "0.0"),
        (np.int64(3), "3"),
        (2, "2"),  # an int stays an int
        (True, "true"),
        (None, "null"),
        ((1.23456789, float("nan"), 2), "[1.234568, null, 2]"),
        ([np.float32(0.5), None], "[0.5, null]"),
        (np.array([0.1, np.inf]), "[0.1, null]"),
    ],
)
def test_evidence_numbers_are_rounded_to_6_digits_and_non_finite_is_null(value, text):
    """Every kind of value a details field holds, as the document writes it."""
    evidence = HazardEvidence(rule="r", label_rule="l", top_height_m=value)
    assert json.dumps(evidence_to_json(evidence)["top_height_m"]) == text


@pytest.mark.parametrize(
    ("vector", "text"),
    [
        ((1.23456, 2.0, 3.00004), "[1.2346, 2.0, 3.0]"),
        ((float("nan"), float("inf"), None), "[null, null, null]"),
        (np.array([0.5, -0.25, 7.0], np.float32), "[0.5, -0.25, 7.0]"),
    ],
)
def test_hazard_vectors_are_rounded_to_4_digits_and_non_finite_is_null(vector, text):
    cat = dataclasses.replace(_hazards()[0][0], position_world_m=vector)
    doc = hazard_to_json(cat)
    assert json.dumps(doc["position_world"]) == text
