"""``fallguard eval real``: the whole pipeline scored on hand-annotated real frames.

Data: folders of frames (any layout :func:`fallguard.io.open_source` reads) with an
``annotations.json`` in the ``fallguard-real-floor/1`` format of ``../shared/data/README.md``::

    {"format": "fallguard-real-floor/1",
     "camera": {"fx": .., "fy": .., "cx": .., "cy": .., "width": .., "height": ..,
                "depth_scale": ..},                      # optional, else camera.json
     "frames": {"NAME": {"objects": [{"label": "laptop", "kind": "thing",
                                       "box": [x0, y0, x1, y1]}],
                         "ignore": [[x0, y0, x1, y1]], "notes": ".."}}}

Boxes are pixels, ``x1, y1`` exclusive. ``kind``: ``thing`` (must be a hazard), ``animal``
(must be a ``moderate`` hazard), ``furniture`` (neutral), ``person`` (a hazard on it is
false).

Scoring (the rule of the shared data's README; :class:`ScoringRule` holds its numbers):
a hazard *matches* an annotated object when their IoU is >= 0.3 or at least 60 % of the
hazard's box lies inside the object's box. Of several objects it matches, the one with
the highest IoU wins (the tighter box: a cup's hazard goes to the cup, not to the table
box around it). Matched to a thing, it *finds* it; further hazards on the same thing are
*splits*. Matched to an animal it finds it only when ``moderate`` (otherwise it is a
*wrong severity*, neither found nor false). Matched to furniture: neutral. Matched to a
person: a false alarm. Unmatched and at least 50 % inside one ignore box: neutral.
Anything else: a false alarm. Only reported hazards (severity above none) are scored;
ruled-out objects are not. Recall is over things and animals.

Label accuracy: a hazard that finds a thing or animal names it right when its category
is the category of the annotation's label (:func:`annotation_category`: the label, else
its words without the parenthesized remark, else its last word, through
:func:`fallguard.vocab.category_of`); an annotation whose label no class names is
category ``other``, which an ``unknown object`` names right. Time: the pipeline's own
``total`` per frame (models loaded once before).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from fallguard.boxes import Box, box_areas, box_overlaps
from fallguard.errors import InputError
from fallguard.frame import CameraIntrinsics
from fallguard.io.noisier import ExtraDepthNoise, add_depth_noise
from fallguard.io.resample import Resampling, resample_frame, resampling
from fallguard.vocab.categories import OTHER
from fallguard.vocab.hazard import Hazard, Severity
from fallguard.vocab.ontology import category_of

DESCRIPTION = (
    "the whole pipeline on annotated real frames: things found, splits, false, labels, time"
)

ANNOTATIONS_FILE = "annotations.json"
FORMAT_ID = "fallguard-real-floor/1"
KINDS = ("thing", "animal", "furniture", "person")
# Kinds that recall counts (a hazard must be reported on them).
TARGET_KINDS = ("thing", "animal")
# The shared real data beside the repository (as in the tests), or $FALLGUARD_SHARED_DATA.
DEFAULT_DATA = Path(
    os.environ.get(
        "FALLGUARD_SHARED_DATA", Path(__file__).resolve().parents[3].parent / "shared" / "data"
    )
)

# Outcomes of one scored hazard.
FOUND, SPLIT, WRONG_SEVERITY = "found", "split", "wrong_severity"
ON_FURNITURE, IGNORED, FALSE = "furniture", "ignored", "false"
NEUTRAL_OUTCOMES = (ON_FURNITURE, IGNORED)


@dataclass(frozen=True)
class ScoringRule:
    """The numbers of the real-floor scoring rule.

    Attributes
    ----------
    match_iou_min : float
        A hazard matches an object at this box IoU or more ...
    match_inside_min : float
        ... or when at least this share of the hazard's box area lies inside the
        object's box (a hazard on part of a big thing).
    ignore_inside_min : float
        An unmatched hazard with at least this share of its box inside one ignore box
        is neutral.
    animal_severity : Severity
        The severity an animal must be reported with to count as found.
    """

    match_iou_min: float = 0.3
    match_inside_min: float = 0.6
    ignore_inside_min: float = 0.5
    animal_severity: Severity = Severity.MODERATE


@dataclass(frozen=True)
class AnnotatedObject:
    """One hand-annotated object: ``kind`` is one of :data:`KINDS`, box in pixels."""

    label: str
    kind: str
    box_px: Box


@dataclass(frozen=True)
class FrameAnnotation:
    """The annotation of one frame: its objects and its ignore boxes (pixels)."""

    frame_id: str
    objects: tuple[AnnotatedObject, ...] = ()
    ignore_px: tuple[Box, ...] = ()
    notes: str = ""


@dataclass(frozen=True)
class AnnotationSet:
    """An ``annotations.json`` file read and checked.

    Attributes
    ----------
    path : Path
        The file.
    frames : dict of frame id to FrameAnnotation, in file order
    intrinsics : CameraIntrinsics or None
        From the optional ``camera`` entry; None: the folder's own camera file.
    depth_scale_m : float or None
        Metres per depth-PNG unit from the ``camera`` entry; None: the folder's.
    """

    path: Path
    frames: dict[str, FrameAnnotation]
    intrinsics: CameraIntrinsics | None = None
    depth_scale_m: float | None = None

    @property
    def folder(self) -> Path:
        return self.path.parent

    @property
    def name(self) -> str:
        return self.folder.name


@dataclass
class HazardVerdict:
    """How one reported hazard was scored.

    ``outcome`` is one of found, split, wrong_severity, furniture, ignored, false;
    ``matched_label`` / ``matched_kind`` name the annotated object it matched (None when
    unmatched); ``distance_m`` is its distance from the camera (None when unknown);
    ``rule`` is the rule that gave its severity (``Hazard.evidence.rule``);
    ``label_correct`` says whether a hazard that found a thing or animal named its
    category right (None for the other outcomes).
    """

    hazard_id: int
    label: str
    severity: str
    distance_m: float | None
    rule: str
    reason: str
    box_px: Box
    outcome: str
    matched_label: str | None = None
    matched_kind: str | None = None
    iou: float = 0.0
    inside: float = 0.0
    category: str = OTHER
    label_correct: bool | None = None


@dataclass
class FrameScore:
    """Scores of one frame (see the module docstring for the rule).

    ``targets`` counts things and animals; ``false_high`` the false alarms of severity
    high or above; ``missed`` lists the labels of the things and animals not found;
    ``labels_correct`` counts the finding hazards that named their thing's category;
    ``people`` the annotated people, ``on_people`` the hazards on them (false alarms
    counted apart: a fall alarm on a standing person) and ``person_hazards`` the hazards
    reported as a person (a person on the floor, by the rules).
    """

    frame_id: str
    targets: int
    found: int
    splits: int
    false_alarms: int
    false_high: int
    neutral: int
    wrong_severity: int
    labels_correct: int = 0
    missed: list[str] = field(default_factory=list)
    verdicts: list[HazardVerdict] = field(default_factory=list)
    floor: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    total_ms: float | None = None
    people: int = 0
    on_people: int = 0
    person_hazards: int = 0


# --- reading annotations ------------------------------------------------------------------


def _fail(path: Path, where: str, problem: str) -> InputError:
    return InputError(path, f"{where}: {problem}")


def _finite(path: Path, where: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(path, where, f"must be a finite number, got {value!r}")
    return float(value)


def _box(path: Path, where: str, value: Any) -> Box:
    if not isinstance(value, list | tuple) or len(value) != 4:
        raise _fail(path, where, f"must be a box [x0, y0, x1, y1], got {value!r}")
    x0, y0, x1, y1 = (_finite(path, f"{where}[{i}]", v) for i, v in enumerate(value))
    if x1 <= x0 or y1 <= y0:
        raise _fail(path, where, f"box {list(value)} is empty (needs x0 < x1 and y0 < y1)")
    return (x0, y0, x1, y1)


def _mapping(path: Path, where: str, value: Any) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise _fail(path, where, f"must be a mapping, got {type(value).__name__}")
    return value


def _list(path: Path, where: str, value: Any) -> list[Any]:
    if not isinstance(value, list):
        raise _fail(path, where, f"must be a list, got {type(value).__name__}")
    return value


def _camera(path: Path, data: dict[str, Any]) -> tuple[CameraIntrinsics, float | None]:
    values: dict[str, float] = {}
    for key in ("fx", "fy", "cx", "cy", "width", "height"):
        if key not in data:
            raise _fail(path, f"camera.{key}", "missing")
        values[key] = _finite(path, f"camera.{key}", data[key])
    for key in ("width", "height"):
        if values[key] != int(values[key]) or values[key] <= 0:
            raise _fail(path, f"camera.{key}", f"must be a positive integer, got {data[key]!r}")
    scale = None
    if data.get("depth_scale") is not None:
        scale = _finite(path, "camera.depth_scale", data["depth_scale"])
        if scale <= 0:
            raise _fail(path, "camera.depth_scale", f"must be positive, got {scale!r}")
    try:
        intr = CameraIntrinsics(
            values["fx"],
            values["fy"],
            values["cx"],
            values["cy"],
            int(values["width"]),
            int(values["height"]),
        )
    except InputError as exc:
        raise _fail(path, "camera", exc.problem) from None
    return intr, scale


def _frame(path: Path, frame_id: str, data: Any) -> FrameAnnotation:
    where = f"frames.{frame_id}"
    data = _mapping(path, where, data)
    objects = []
    for i, obj in enumerate(_list(path, f"{where}.objects", data.get("objects", []))):
        at = f"{where}.objects[{i}]"
        obj = _mapping(path, at, obj)
        for key in ("label", "kind", "box"):
            if key not in obj:
                raise _fail(path, f"{at}.{key}", "missing")
        if not isinstance(obj["label"], str):
            raise _fail(path, f"{at}.label", f"must be a string, got {obj['label']!r}")
        if obj["kind"] not in KINDS:
            raise _fail(
                path, f"{at}.kind", f"must be one of {', '.join(KINDS)}, got {obj['kind']!r}"
            )
        objects.append(
            AnnotatedObject(obj["label"], obj["kind"], _box(path, f"{at}.box", obj["box"]))
        )
    ignore = tuple(
        _box(path, f"{where}.ignore[{i}]", b)
        for i, b in enumerate(_list(path, f"{where}.ignore", data.get("ignore", [])))
    )
    notes = data.get("notes", "")
    return FrameAnnotation(
        frame_id, tuple(objects), ignore, notes if isinstance(notes, str) else ""
    )


def read_annotations(folder_or_file: str | Path) -> AnnotationSet:
    """Read and check ``annotations.json`` (a folder holding it, or the file itself).

    Raises
    ------
    InputError
        Missing folder or file, unreadable JSON, or a field of the wrong form; the
        message names the file and the field (``frames.NAME.objects[2].kind``).
    """
    given = Path(folder_or_file)
    if not given.exists():
        raise InputError(given, "no such file or folder")
    path = given / ANNOTATIONS_FILE if given.is_dir() else given
    if not path.is_file():
        raise InputError(path, "not found: an annotated folder needs its annotations.json")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(
            path, f"unreadable JSON at line {exc.lineno} column {exc.colno}: {exc.msg}"
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, f"cannot read ({exc.__class__.__name__})") from None
    data = _mapping(path, "top level", data)
    if data.get("format") != FORMAT_ID:
        raise _fail(path, "format", f"must be {FORMAT_ID!r}, got {data.get('format')!r}")
    if "frames" not in data:
        raise _fail(path, "frames", "missing")
    frames_data = _mapping(path, "frames", data["frames"])
    if not frames_data:
        raise _fail(path, "frames", "empty: nothing to score")
    frames = {str(k): _frame(path, str(k), v) for k, v in frames_data.items()}
    intrinsics, scale = None, None
    if data.get("camera") is not None:
        intrinsics, scale = _camera(path, _mapping(path, "camera", data["camera"]))
    return AnnotationSet(path, frames, intrinsics, scale)


# --- scoring ------------------------------------------------------------------------------


def _inside_fraction(inner_px: np.ndarray, outer_px: np.ndarray) -> np.ndarray:
    """Share of each inner box's area inside each outer box, shape (N, M)."""
    inner = np.asarray(inner_px, dtype=np.float64).reshape(-1, 4)
    outer = np.asarray(outer_px, dtype=np.float64).reshape(-1, 4)
    a_in, a_out = box_areas(inner)[:, None], box_areas(outer)[None, :]
    # Overlap over the smaller box, times the smaller area: the intersection.
    inter = box_overlaps(inner, outer, "min") * np.minimum(a_in, a_out)
    fraction: np.ndarray = np.divide(inter, a_in, out=np.zeros_like(inter), where=a_in > 0)
    return fraction


def annotation_category(label: str) -> str:
    """The hazard category of an annotation's free-text label: the label itself, else
    without its parenthesized remark (``"traffic cone (red)"``), else its last word
    (``"plastic bottle"`` -> ``bottle``); ``other`` when none is a class name."""
    plain = label.split("(")[0].strip()
    for key in (label, plain, plain.split(" ")[-1] if plain else ""):
        if key and (cat := category_of(key)) != OTHER:
            return cat
    return OTHER


def _distance_m(hazard: Hazard) -> float | None:
    if hazard.position_camera_m is None:
        return None
    return float(np.linalg.norm(hazard.position_camera_m))


def score_frame(
    hazards: Sequence[Hazard], annotation: FrameAnnotation, rule: ScoringRule | None = None
) -> FrameScore:
    """Score the reported hazards of one frame against its annotation.

    Parameters
    ----------
    hazards : the frame's hazards (``DetectionResult.hazards``); severity ``none`` ones
        are skipped.
    annotation : the frame's objects and ignore boxes.
    rule : the matching thresholds (default: the shared data's rule).
    """
    rule = rule or ScoringRule()
    reported = [h for h in hazards if h.severity is not Severity.NONE]
    objects = annotation.objects
    h_boxes = np.array([h.box_px for h in reported], dtype=np.float64).reshape(-1, 4)
    o_boxes = np.array([o.box_px for o in objects], dtype=np.float64).reshape(-1, 4)
    iou = box_overlaps(h_boxes, o_boxes, "iou")
    inside = _inside_fraction(h_boxes, o_boxes)
    ignore = _inside_fraction(h_boxes, np.array(annotation.ignore_px).reshape(-1, 4))
    matches = (iou >= rule.match_iou_min) | (inside >= rule.match_inside_min)
    found_by: dict[int, int] = {}  # object index -> hazards that found it
    verdicts = []
    # Hazards in report order (most severe, then nearest): the first on a thing finds it.
    for i, h in enumerate(reported):
        j = int(np.argmax(np.where(matches[i], iou[i], -1.0))) if matches[i].any() else -1
        obj = objects[j] if j >= 0 else None
        if obj is None:
            in_ignore = ignore.shape[1] > 0 and float(ignore[i].max()) >= rule.ignore_inside_min
            outcome = IGNORED if in_ignore else FALSE
        elif obj.kind == "furniture":
            outcome = ON_FURNITURE
        elif obj.kind == "person":
            outcome = FALSE
        elif obj.kind == "animal" and h.severity is not rule.animal_severity:
            outcome = WRONG_SEVERITY
        else:
            outcome = SPLIT if j in found_by else FOUND
            found_by[j] = found_by.get(j, 0) + 1
        correct = None
        if outcome == FOUND and obj is not None:
            correct = h.category == annotation_category(obj.label)
        verdicts.append(
            HazardVerdict(
                hazard_id=int(h.id),
                label=h.label,
                severity=str(h.severity),
                distance_m=_distance_m(h),
                rule=h.evidence.rule,
                reason=h.reason,
                box_px=tuple(float(v) for v in h.box_px),  # type: ignore[arg-type]
                outcome=outcome,
                matched_label=obj.label if obj else None,
                matched_kind=obj.kind if obj else None,
                iou=float(iou[i, j]) if j >= 0 else 0.0,
                inside=float(inside[i, j]) if j >= 0 else 0.0,
                category=h.category,
                label_correct=correct,
            )
        )
    targets = [j for j, o in enumerate(objects) if o.kind in TARGET_KINDS]
    false = [v for v in verdicts if v.outcome == FALSE]
    return FrameScore(
        frame_id=annotation.frame_id,
        targets=len(targets),
        found=sum(j in found_by for j in targets),
        splits=sum(v.outcome == SPLIT for v in verdicts),
        false_alarms=len(false),
        false_high=sum(Severity(v.severity).rank >= Severity.HIGH.rank for v in false),
        neutral=sum(v.outcome in NEUTRAL_OUTCOMES for v in verdicts),
        wrong_severity=sum(v.outcome == WRONG_SEVERITY for v in verdicts),
        labels_correct=sum(bool(v.label_correct) for v in verdicts),
        missed=[objects[j].label for j in targets if j not in found_by],
        verdicts=verdicts,
        people=sum(o.kind == "person" for o in objects),
        on_people=sum(v.matched_kind == "person" and v.outcome == FALSE for v in verdicts),
        person_hazards=sum(v.category == "person" for v in verdicts),
    )


def summarize(frames: Sequence[FrameScore]) -> dict[str, Any]:
    """Totals over frames: things found / total, recall, splits, false (and false
    ``high``) hazards per frame, false alarms counted by the rule that gave them, label
    accuracy over the things found, and the median and largest time per frame."""
    n = len(frames)
    targets = sum(f.targets for f in frames)
    found = sum(f.found for f in frames)
    false = sum(f.false_alarms for f in frames)
    false_high = sum(f.false_high for f in frames)
    by_rule: dict[str, int] = {}
    for f in frames:
        for v in f.verdicts:
            if v.outcome == FALSE:
                by_rule[v.rule] = by_rule.get(v.rule, 0) + 1
    times = [f.total_ms for f in frames if f.total_ms is not None]
    return {
        "frames": n,
        "targets": targets,
        "found": found,
        "recall": found / targets if targets else None,
        "splits": sum(f.splits for f in frames),
        "wrong_severity": sum(f.wrong_severity for f in frames),
        "false_alarms": false,
        "false_high": false_high,
        "neutral": sum(f.neutral for f in frames),
        "false_per_frame": false / n if n else None,
        "false_high_per_frame": false_high / n if n else None,
        "false_by_rule": dict(sorted(by_rule.items(), key=lambda kv: -kv[1])),
        "floor_found": sum(bool(f.floor.get("found")) for f in frames),
        "labels_correct": sum(f.labels_correct for f in frames),
        "label_accuracy": sum(f.labels_correct for f in frames) / found if found else None,
        "total_ms_median": statistics.median(times) if times else None,
        "total_ms_max": max(times) if times else None,
        "people": sum(f.people for f in frames),
        "hazards_on_people": sum(f.on_people for f in frames),
        "person_hazards": sum(f.person_hazards for f in frames),
    }


# --- running the pipeline -----------------------------------------------------------------


def default_folders(data: Path = DEFAULT_DATA) -> list[Path]:
    """The folders of ``data`` that hold an ``annotations.json``, by name."""
    if not data.is_dir():
        raise InputError(data, "shared data folder absent: name the annotated folders to score")
    found = sorted(p for p in data.iterdir() if (p / ANNOTATIONS_FILE).is_file())
    if not found:
        raise InputError(data, f"no sub-folder with an {ANNOTATIONS_FILE}")
    return found


def _floor_summary(floor: Any) -> dict[str, Any]:
    def num(v: float) -> float | None:
        return float(v) if math.isfinite(v) else None

    return {
        "found": bool(floor.found),
        "camera_height_m": num(floor.camera_height_m),
        "camera_pitch_deg": num(floor.camera_pitch_deg),
        "inlier_ratio": float(floor.inlier_ratio),
        "reason": floor.reason,
    }


def resampled_annotation(annotation: FrameAnnotation, r: Resampling) -> FrameAnnotation:
    """``annotation`` with its boxes in the image that ``r`` makes; objects left wholly
    outside the crop are dropped, partly cut ones keep the part in view."""
    objects = []
    for o in annotation.objects:
        box = r.box(o.box_px)
        if box is not None:
            objects.append(replace(o, box_px=box))
    ignore = tuple(b for b in (r.box(b) for b in annotation.ignore_px) if b is not None)
    return replace(annotation, objects=tuple(objects), ignore_px=ignore)


def evaluate_set(
    annotations: AnnotationSet,
    pipeline: Any,
    depth_scale_m: float | None = None,
    rule: ScoringRule | None = None,
    resample_px: tuple[int, int] | None = None,
    depth_noise: ExtraDepthNoise | None = None,
) -> list[FrameScore]:
    """Run ``pipeline`` (a :class:`fallguard.pipeline.Pipeline`) on every annotated frame
    of one folder and score it.

    ``depth_scale_m`` overrides the annotation's and the folder's depth scale.
    ``resample_px`` (width, height): every frame is first made the frame of that image
    mode of the same camera (`fallguard.io.resample`), and its annotation with it.
    ``depth_noise``: then the error of a noisier depth camera is added to every frame
    (`fallguard.io.noisier`).

    Raises
    ------
    InputError
        The folder cannot be read, or an annotated frame is not in it.
    """
    from fallguard.io.base import IndexedSource
    from fallguard.io.sources import open_source

    scale = depth_scale_m if depth_scale_m is not None else annotations.depth_scale_m
    source = open_source(annotations.folder, camera=annotations.intrinsics, depth_scale_m=scale)
    records = {r.frame_id: r for r in getattr(source, "records", [])}
    frames: dict[str, Any] = {}
    if records:
        assert isinstance(source, IndexedSource)  # only indexed sources list records
        for frame_id in annotations.frames:
            if frame_id in records:
                frames[frame_id] = source.load_record(records[frame_id])
    else:  # a source without an index (a bag): read through it
        frames = {f.frame_id: f for f in source if f.frame_id in annotations.frames}
    absent = [k for k in annotations.frames if k not in frames]
    if absent:
        raise _fail(
            annotations.path, f"frames.{absent[0]}", f"no such frame in {annotations.folder}"
        )
    scores = []
    for frame_id, annotation in annotations.frames.items():
        frame = frames[frame_id]
        if resample_px is not None:
            h, w = frame.color.shape[:2]
            annotation = resampled_annotation(annotation, resampling(w, h, *resample_px))
            frame = resample_frame(frame, *resample_px)
        if depth_noise is not None:
            frame = add_depth_noise(frame, depth_noise)
        result = pipeline.process(frame)
        score = score_frame(result.hazards, annotation, rule)
        score.floor = _floor_summary(result.floor)
        score.warnings = list(result.warnings)
        total_ms = result.timings_ms.get("total")
        score.total_ms = float(total_ms) if total_ms is not None else None
        scores.append(score)
    return scores


def evaluate(
    folders: Sequence[str | Path],
    config: Any = None,
    depth_scale_m: float | None = None,
    rule: ScoringRule | None = None,
    resample_px: tuple[int, int] | None = None,
    depth_noise: ExtraDepthNoise | None = None,
) -> dict[str, Any]:
    """Score the pipeline on annotated folders; JSON-ready per-frame scores and totals.

    Parameters
    ----------
    folders : annotated folders (each with ``annotations.json``).
    config : PipelineConfig or None (defaults).
    depth_scale_m : override of every set's depth scale (metres per unit).
    resample_px : (width, height) image mode every frame is resampled to (see
        `evaluate_set`); None: as recorded.
    depth_noise : error added to every frame's depth (see `evaluate_set`); None: none.

    Returns
    -------
    dict with ``sets`` (per folder: ``name``, ``folder``, ``frames`` and ``total``),
    ``total`` over every frame and ``rule`` (the scoring thresholds).
    """
    from fallguard.pipeline import Pipeline

    rule = rule or ScoringRule()
    sets = [read_annotations(f) for f in folders]  # check every file before the models load
    pipeline = Pipeline(config)
    out_sets, every = [], []
    for ann in sets:
        scores = evaluate_set(ann, pipeline, depth_scale_m, rule, resample_px, depth_noise)
        every.extend(scores)
        out_sets.append(
            {
                "name": ann.name,
                "folder": str(ann.folder),
                "total": summarize(scores),
                "frames": [asdict(s) for s in scores],
            }
        )
    out: dict[str, Any] = {"rule": asdict(rule), "sets": out_sets, "total": summarize(every)}
    if resample_px is not None:
        out["resampled_to_px"] = list(resample_px)
    if depth_noise is not None:
        out["extra_depth_noise"] = asdict(depth_noise)
    return out


# --- report and command -------------------------------------------------------------------


def _fmt_distance(d: float | None) -> str:
    return f"{d:.2f} m" if d is not None else "? m"


def _fmt_ratio(value: float | None, width: int) -> str:
    return f"{value:>{width}.2f}" if value is not None else f"{'-':>{width}}"


def _fmt_ms(value: float | None, width: int) -> str:
    return f"{value:>{width}.0f}" if value is not None else f"{'-':>{width}}"


def format_report(report: dict[str, Any]) -> str:
    """Per-frame lines (found, splits, false alarms with label, severity, distance, rule)
    and a table of totals per set and overall (with the annotated people, the hazards on
    them and the hazards reported as a person)."""
    lines = []
    for s in report["sets"]:
        lines.append(f"{s['name']} ({s['folder']})")
        for f in s["frames"]:
            floor = "floor" if f["floor"].get("found") else "NO floor"
            ms = f"; {f['total_ms']:.0f} ms" if f.get("total_ms") is not None else ""
            lines.append(
                f"  {f['frame_id']}: {f['found']}/{f['targets']} found, {f['splits']} splits, "
                f"{f['false_alarms']} false ({f['false_high']} high), {f['neutral']} neutral, "
                f"{f['labels_correct']}/{f['found']} labels right; {floor}{ms}"
            )
            for v in f["verdicts"]:
                if v["outcome"] in NEUTRAL_OUTCOMES:
                    continue
                on = f" on {v['matched_label']}" if v["matched_label"] else ""
                if v["label_correct"] is False:
                    on += " (wrong label)"
                lines.append(
                    f"    {v['outcome']:<8} #{v['hazard_id']} {v['label']} / {v['severity']} "
                    f"at {_fmt_distance(v['distance_m'])}, rule {v['rule']}{on}"
                )
            for label in f["missed"]:
                lines.append(f"    missed   {label}")
    header = (
        f"{'set':<16} {'frames':>6} {'found':>7} {'recall':>6} {'splits':>6} "
        f"{'false/frame':>11} {'high/frame':>10} {'labels':>6} {'ms/frame':>8} "
        f"{'people':>6} {'on them':>7} {'as person':>9}"
    )
    lines += ["", header]
    rows = [(s["name"], s["total"]) for s in report["sets"]] + [("overall", report["total"])]
    for name, t in rows:
        lines.append(
            f"{name:<16} {t['frames']:>6} {t['found']:>3}/{t['targets']:<3} "
            f"{_fmt_ratio(t['recall'], 6)} {t['splits']:>6} "
            f"{_fmt_ratio(t['false_per_frame'], 11)} {_fmt_ratio(t['false_high_per_frame'], 10)} "
            f"{_fmt_ratio(t['label_accuracy'], 6)} {_fmt_ms(t['total_ms_median'], 8)} "
            f"{t['people']:>6} {t['hazards_on_people']:>7} {t['person_hazards']:>9}"
        )
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "folders",
        nargs="*",
        type=Path,
        help="annotated folders (default: those of ../shared/data with an annotations.json)",
    )
    parser.add_argument("--config", type=Path, help="pipeline config TOML")
    parser.add_argument(
        "--depth-scale", type=float, help="metres per depth unit for every set (overrides theirs)"
    )
    parser.add_argument(
        "--resample",
        type=image_size,
        metavar="WxH",
        help="score every frame resampled to this image mode of its camera (e.g. 848x480)",
    )
    parser.add_argument(
        "--add-depth-noise",
        type=float,
        metavar="K",
        help="add a stereo-like depth error of sigma K * z^2 (K per metre; 0.002 is about a "
        "D415's own) to every frame: the depth path on a noisier camera",
    )
    parser.add_argument(
        "--noise-window",
        type=int,
        default=ExtraDepthNoise.window_px,
        metavar="PX",
        help="box window (pixels) over which the added error is correlated (default 7)",
    )
    parser.add_argument(
        "--noise-seed", type=int, default=0, help="seed of the added error (default 0)"
    )
    parser.add_argument("--json", type=Path, metavar="OUT", help="also write the figures here")


def image_size(text: str) -> tuple[int, int]:
    """``"848x480"`` as (848, 480); argparse's error for anything else."""
    w, sep, h = text.lower().partition("x")
    if not sep or not w.isdigit() or not h.isdigit() or int(w) < 1 or int(h) < 1:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 848x480, got {text!r}")
    return int(w), int(h)


def run(args: argparse.Namespace) -> int:
    from fallguard.pipeline import PipelineConfig

    folders = list(args.folders) or default_folders()
    for folder in folders:
        if not folder.exists():
            raise InputError(folder, "no such folder")
    config = PipelineConfig.from_file(args.config) if args.config else PipelineConfig()
    noise = None
    if args.add_depth_noise is not None:
        noise = ExtraDepthNoise(args.add_depth_noise, args.noise_window, args.noise_seed)
    report = evaluate(
        folders, config, args.depth_scale, resample_px=args.resample, depth_noise=noise
    )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(report, indent=1, default=float) + "\n")
    print(format_report(report))
    return 0
