"""``fallguard eval real``: the real-floor scoring rule, its annotation reader, and the
figures on the annotated frames of ../shared/data (skipped when absent)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from fallguard.cli import main
from fallguard.errors import InputError
from fallguard.eval.real_floor import (
    AnnotatedObject,
    FrameAnnotation,
    annotation_category,
    default_folders,
    evaluate,
    evaluate_set,
    read_annotations,
    score_frame,
    summarize,
)
from fallguard.vocab.hazard import Hazard, HazardEvidence, Severity

HIGH, MODERATE, NONE = Severity.HIGH, Severity.MODERATE, Severity.NONE

# One frame with one object of each kind and an ignore band at the bottom.
FRAME = FrameAnnotation(
    "f",
    objects=(
        AnnotatedObject("box", "thing", (100, 100, 200, 200)),
        AnnotatedObject("chair", "furniture", (300, 100, 400, 300)),
        AnnotatedObject("person", "person", (500, 0, 600, 400)),
        AnnotatedObject("cat", "animal", (0, 300, 100, 400)),
    ),
    ignore_px=((200, 400, 640, 480),),
)


def _hz(box, severity=HIGH, hazard_id=1, label="x", category="other") -> Hazard:
    return Hazard(
        hazard_id,
        label,
        category,
        severity,
        "r",
        ("depth",),
        0.5,
        tuple(float(v) for v in box),
        (0.0, 0.0, 2.0),
        None,
        0.0,
        None,
        HazardEvidence(rule="category"),
    )


CAT = (5, 305, 95, 395)


@pytest.mark.parametrize(
    ("case", "hazards", "expected"),
    [
        # expected: (found, splits, false, false high, neutral, wrong severity, missed)
        ("nothing reported", [], (0, 0, 0, 0, 0, 0, ["box", "cat"])),
        ("IoU 0.68", [_hz((110, 110, 210, 210))], (1, 0, 0, 0, 0, 0, ["cat"])),
        # IoU 0.25 but 60 % of the hazard inside the box: found
        ("60 % inside", [_hz((170, 100, 220, 200))], (1, 0, 0, 0, 0, 0, ["cat"])),
        # IoU 0.2, 50 % inside: neither rule, and not in the ignore band: false
        ("50 % inside", [_hz((175, 100, 225, 200))], (0, 0, 1, 1, 0, 0, ["box", "cat"])),
        ("small piece inside", [_hz((140, 140, 150, 150))], (1, 0, 0, 0, 0, 0, ["cat"])),
        (
            "two halves: one split",
            [_hz((100, 100, 150, 200)), _hz((150, 100, 200, 200), hazard_id=2)],
            (1, 1, 0, 0, 0, 0, ["cat"]),
        ),
        ("on furniture: neutral", [_hz((310, 110, 390, 290))], (0, 0, 0, 0, 1, 0, ["box", "cat"])),
        ("on a person: false", [_hz((500, 0, 600, 400))], (0, 0, 1, 1, 0, 0, ["box", "cat"])),
        (
            "moderate on a person: false, not high",
            [_hz((500, 0, 600, 400), MODERATE)],
            (0, 0, 1, 0, 0, 0, ["box", "cat"]),
        ),
        ("inside ignore", [_hz((300, 420, 400, 480))], (0, 0, 0, 0, 1, 0, ["box", "cat"])),
        ("50 % in ignore", [_hz((150, 400, 250, 480))], (0, 0, 0, 0, 1, 0, ["box", "cat"])),
        ("40 % in ignore", [_hz((150, 380, 250, 480))], (0, 0, 1, 1, 0, 0, ["box", "cat"])),
        ("cat moderate: found", [_hz(CAT, MODERATE)], (1, 0, 0, 0, 0, 0, ["box"])),
        ("cat high: wrong severity", [_hz(CAT, HIGH)], (0, 0, 0, 0, 0, 1, ["box", "cat"])),
        (
            "cat high then moderate",
            [_hz(CAT, HIGH), _hz(CAT, MODERATE, hazard_id=2)],
            (1, 0, 0, 0, 0, 1, ["box"]),
        ),
        (
            "ruled out: not scored",
            [_hz((500, 0, 600, 400), NONE)],
            (0, 0, 0, 0, 0, 0, ["box", "cat"]),
        ),
    ],
)
def test_score_frame_rule(case, hazards, expected) -> None:
    s = score_frame(hazards, FRAME)
    got = (s.found, s.splits, s.false_alarms, s.false_high, s.neutral, s.wrong_severity, s.missed)
    assert got == expected, case
    assert s.targets == 2  # the thing and the animal; furniture and person are not targets
    assert len(s.verdicts) == sum(h.severity is not NONE for h in hazards)


@pytest.mark.parametrize(
    ("hazards", "people"),
    [
        ([], (1, 0, 0)),
        ([_hz((500, 0, 600, 400), label="person", category="person")], (1, 1, 1)),
        ([_hz((500, 0, 600, 400)), _hz(CAT, MODERATE)], (1, 1, 0)),
    ],
)
def test_people_are_counted_apart(hazards, people) -> None:
    s = score_frame(hazards, FRAME)
    assert (s.people, s.on_people, s.person_hazards) == people
    total = summarize([s, s])
    assert (total["people"], total["hazards_on_people"], total["person_hazards"]) == tuple(
        2 * n for n in people
    )


@pytest.mark.parametrize(
    ("label", "category"),
    [
        ("laptop", "cable/electronics"),
        ("plastic bottle (upright)", "bottle/cup"),  # remark dropped, then the last word
        ("cat", "animal"),
        ("rock (~6 cm)", "other"),  # no class names it
        ("small cardboard box", "other"),
    ],
)
def test_annotation_category(label: str, category: str) -> None:
    assert annotation_category(label) == category


@pytest.mark.parametrize(
    ("hazards", "correct"),
    [
        ([_hz((110, 110, 210, 210), label="carton", category="bag/container")], 0),
        ([_hz((110, 110, 210, 210), label="unknown object")], 1),  # the box is "other"
        ([_hz(CAT, MODERATE, label="tabby", category="animal")], 1),
        # a split does not count twice; a false hazard has no label score
        ([_hz((100, 100, 150, 200)), _hz((150, 100, 200, 200), hazard_id=2)], 1),
        ([_hz((500, 0, 600, 400), label="dog", category="animal")], 0),
    ],
)
def test_label_accuracy_counts_found_hazards_of_the_right_category(hazards, correct) -> None:
    s = score_frame(hazards, FRAME)
    assert s.labels_correct == correct
    assert [v.label_correct for v in s.verdicts if v.outcome != "found"] == [None] * (
        len(s.verdicts) - s.found
    )


def test_eval_floors_is_an_alias_of_eval_real(tmp_path: Path, capsys) -> None:
    assert main(["eval", "floors", str(tmp_path / "absent")]) == 2
    assert capsys.readouterr().err.strip().endswith("absent: no such folder")


def test_a_hazard_goes_to_the_tighter_box() -> None:
    # A cup on a table: the hazard lies inside both boxes; the cup's (higher IoU) wins.
    frame = FrameAnnotation(
        "t",
        objects=(
            AnnotatedObject("table", "furniture", (0, 0, 640, 300)),
            AnnotatedObject("cup", "thing", (10, 10, 50, 50)),
        ),
    )
    s = score_frame([_hz((12, 12, 48, 48))], frame)
    assert (s.found, s.neutral) == (1, 0)
    v = s.verdicts[0]
    assert (v.outcome, v.matched_label, v.matched_kind) == ("found", "cup", "thing")
    assert v.iou == pytest.approx(36 * 36 / (40 * 40))
    assert v.inside == pytest.approx(1.0)
    assert v.distance_m == pytest.approx(2.0) and v.rule == "category"


# --- the annotation reader -----------------------------------------------------------------


def _valid() -> dict:
    return {
        "format": "fallguard-real-floor/1",
        "camera": {"fx": 525, "fy": 525, "cx": 320, "cy": 240, "width": 640, "height": 480},
        "frames": {
            "a": {
                "objects": [{"label": "box", "kind": "thing", "box": [1, 2, 30, 40]}],
                "ignore": [[0, 0, 10, 10]],
            }
        },
    }


def test_read_annotations_valid(tmp_path: Path) -> None:
    data = _valid()
    data["camera"]["depth_scale"] = 0.0002
    (tmp_path / "annotations.json").write_text(json.dumps(data))
    ann = read_annotations(tmp_path)
    assert ann.name == tmp_path.name and list(ann.frames) == ["a"]
    assert ann.frames["a"].objects == (AnnotatedObject("box", "thing", (1, 2, 30, 40)),)
    assert ann.frames["a"].ignore_px == ((0, 0, 10, 10),)
    assert ann.intrinsics is not None and ann.intrinsics.fx_px == 525
    assert ann.depth_scale_m == 0.0002


def _set(d: dict, path: tuple, value) -> dict:
    node = d
    for key in path[:-1]:
        node = node[key]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


_DELETE = object()
OBJ = ("frames", "a", "objects", 0)


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (("format",), "other/1", "format: must be 'fallguard-real-floor/1'"),
        (("frames",), _DELETE, "frames: missing"),
        (("frames",), {}, "frames: empty"),
        (("frames",), [], "frames: must be a mapping"),
        ((*OBJ, "kind"), "cat", "frames.a.objects[0].kind: must be one of"),
        ((*OBJ, "label"), _DELETE, "frames.a.objects[0].label: missing"),
        ((*OBJ, "box"), [1, 2, 3], "frames.a.objects[0].box: must be a box"),
        ((*OBJ, "box"), [1, "2", 3, 4], "frames.a.objects[0].box[1]: must be a finite number"),
        ((*OBJ, "box"), [30, 2, 1, 40], "frames.a.objects[0].box: box [30, 2, 1, 40] is empty"),
        (("frames", "a", "ignore"), [0, 0, 10, 10], "frames.a.ignore[0]: must be a box"),
        (("frames", "a", "objects"), {"x": 1}, "frames.a.objects: must be a list"),
        (("camera", "fx"), _DELETE, "camera.fx: missing"),
        (("camera", "width"), 640.5, "camera.width: must be a positive integer"),
        (("camera", "depth_scale"), -1, "camera.depth_scale: must be positive"),
    ],
)
def test_read_annotations_names_file_and_field(tmp_path: Path, path, value, message) -> None:
    file = tmp_path / "annotations.json"
    file.write_text(json.dumps(_set(_valid(), path, value)))
    with pytest.raises(InputError) as exc:
        read_annotations(tmp_path)
    assert exc.value.source == str(file)
    assert message in exc.value.problem
    assert "\n" not in str(exc.value)


def test_read_annotations_unreadable_json_and_missing(tmp_path: Path) -> None:
    (tmp_path / "annotations.json").write_text('{"format": ')
    with pytest.raises(InputError, match=r"annotations\.json: unreadable JSON at line 1"):
        read_annotations(tmp_path)
    with pytest.raises(InputError, match="no such file or folder"):
        read_annotations(tmp_path / "absent")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match=r"empty/annotations\.json: not found"):
        read_annotations(empty)


def test_cli_missing_folder_is_one_line(tmp_path: Path, capsys) -> None:
    assert main(["eval", "real", str(tmp_path / "absent")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("absent: no such folder") and "\n" not in err


def test_default_folders_need_annotations(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="shared data folder absent"):
        default_folders(tmp_path / "absent")
    (tmp_path / "plain").mkdir()
    with pytest.raises(InputError, match=r"no sub-folder with an annotations\.json"):
        default_folders(tmp_path)
    (tmp_path / "b").mkdir()
    (tmp_path / "b" / "annotations.json").write_text("{}")
    assert default_folders(tmp_path) == [tmp_path / "b"]


def test_annotated_frame_absent_from_the_folder(tmp_path: Path) -> None:
    cv2.imwrite(str(tmp_path / "b_color.png"), np.zeros((480, 640, 3), np.uint8))
    cv2.imwrite(str(tmp_path / "b_depth.png"), np.full((480, 640), 1000, np.uint16))
    (tmp_path / "annotations.json").write_text(json.dumps(_valid()))
    with pytest.raises(InputError) as exc:
        evaluate_set(read_annotations(tmp_path), pipeline=None)
    assert exc.value.source == str(tmp_path / "annotations.json")
    assert exc.value.problem.startswith("frames.a: no such frame in")


# --- the shared real frames ------------------------------------------------------------------


@pytest.fixture(scope="module")
def real_report(shared_data: Path) -> dict:
    folders = default_folders(shared_data)
    return evaluate(folders)


def _annotated_targets(folder: Path) -> tuple[int, int]:
    data = json.loads((folder / "annotations.json").read_text())
    frames = data["frames"].values()
    targets = sum(o["kind"] in ("thing", "animal") for f in frames for o in f["objects"])
    return len(data["frames"]), targets


@pytest.mark.shared
def test_real_floor_figures_are_consistent(real_report: dict, shared_data: Path) -> None:
    sets = {s["name"]: s for s in real_report["sets"]}
    assert {"pcl_floor", "tum", "nyu_living", "realsense_d415"} <= set(sets)
    for name, s in sets.items():
        t = s["total"]
        assert (t["frames"], t["targets"]) == _annotated_targets(shared_data / name)
        assert 0 <= t["found"] <= t["targets"]
        assert t["false_high"] <= t["false_alarms"]
        assert t["found"] == sum(f["found"] for f in s["frames"])
        assert t["false_alarms"] == sum(f["false_alarms"] for f in s["frames"])
        for f in s["frames"]:
            assert len(f["missed"]) == f["targets"] - f["found"]
            for v in f["verdicts"]:
                assert v["severity"] in ("moderate", "high", "critical") and v["rule"]
    total = real_report["total"]
    assert total["frames"] == sum(s["total"]["frames"] for s in sets.values())
    assert total["found"] == sum(s["total"]["found"] for s in sets.values())
    # Sane bounds, not today's figures: more than half of the things found, the floor
    # seen in every Kinect-class frame, and fewer false hazards than a dozen per frame.
    assert total["recall"] > 0.5
    assert 0.0 <= total["false_per_frame"] < 12.0
    for name in ("pcl_floor", "tum", "nyu_living"):
        assert sets[name]["total"]["floor_found"] == sets[name]["total"]["frames"]
    # The clear case: a laptop and a box alone on a carpet 0.8-0.9 m away, in every frame.
    pcl = sets["pcl_floor"]["total"]
    assert pcl["found"] == pcl["targets"] == 6


@pytest.mark.shared
def test_cli_writes_the_same_figures(real_report: dict, shared_data: Path, tmp_path, capsys):
    out = tmp_path / "floors.json"
    assert main(["eval", "real", str(shared_data / "pcl_floor"), "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    written = json.loads(out.read_text())
    pcl = next(s for s in real_report["sets"] if s["name"] == "pcl_floor")
    keys = ("frames", "targets", "found", "splits", "false_alarms", "false_high", "labels_correct")
    for key in keys:
        assert written["total"][key] == pcl["total"][key], key
    assert "laptop" in printed and printed.rstrip().splitlines()[-1].startswith("overall")
    assert written["total"]["total_ms_median"] > 0 and "ms/frame" in printed
    assert 0.0 <= written["total"]["label_accuracy"] <= 1.0


def test_annotations_follow_a_resampled_frame() -> None:
    from fallguard.eval.real_floor import AnnotatedObject, FrameAnnotation, resampled_annotation
    from fallguard.io.resample import resampling

    ann = FrameAnnotation(
        "f",
        (
            AnnotatedObject("bottle", "thing", (664.0, 394.0, 712.0, 510.0)),
            AnnotatedObject("edge thing", "thing", (0.0, 0.0, 100.0, 720.0)),  # cut off
        ),
        ((0.0, 0.0, 1280.0, 388.0),),
    )
    out = resampled_annotation(ann, resampling(1280, 720, 640, 480))
    assert [(o.label, o.box_px) for o in out.objects] == [("bottle", (336, 262, 368, 340))]
    assert out.ignore_px == ((0, 0, 640, 259),)


def test_resample_option_reads_width_x_height(capsys) -> None:
    from fallguard.eval.real_floor import image_size

    assert image_size("848x480") == (848, 480)
    for bad in ("848", "x480", "848x0", "axb"):
        with pytest.raises(argparse.ArgumentTypeError, match="WIDTHxHEIGHT"):
            image_size(bad)


@pytest.mark.shared
@pytest.mark.parametrize("size_px", [None, (848, 480), (640, 480), (640, 360), (424, 240)])
def test_d415_frames_at_every_camera_mode(shared_data: Path, size_px) -> None:
    # The same five frames as the D415 gives them in its other image modes (centre crop,
    # scaled): every thing but the 5 cm disc cone is found, and nothing false, whatever
    # the grid stride the resolution gets (2, 3 or 4 pixels).
    report = evaluate([shared_data / "realsense_d415"], resample_px=size_px)
    t = report["total"]
    assert (t["found"], t["targets"], t["false_alarms"]) == (8, 9, 0)
    missed = [m for f in report["sets"][0]["frames"] for m in f["missed"]]
    assert missed == ["flat disc cone (~5 cm tall)"]
