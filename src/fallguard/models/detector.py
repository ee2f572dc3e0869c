"""The 2D detector interface, its configuration, shared post-processing and the factory.

Backends (``load_detector(name, ...)``):

- ``nanodet``: the bundled NanoDet (COCO, 416x416) in ``models/nanodet.onnx``; the default.
- ``yolo-onnx``: an Ultralytics YOLO ONNX export (YOLOv5 ``[1, N, 85]`` or YOLOv8/YOLO11
  ``[1, 84, N]`` output), the path is required.
- ``darknet``: YOLOv3 / YOLOv3-spp / YOLOv3-tiny ``.cfg`` + ``.weights`` through OpenCV DNN;
  the path is the ``.cfg`` (the ``.weights`` beside it with the same stem, or ``weights=``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from fallguard.errors import InputError
from fallguard.models.types import Detection2D

DETECTOR_NAMES = ("nanodet", "yolo-onnx", "darknet")
DEFAULT_DETECTOR = "nanodet"


@dataclass(frozen=True)
class DetectorConfig:
    """Post-processing and runtime settings shared by all detector backends.

    Attributes
    ----------
    score_threshold : float
        Keep boxes whose class confidence is at least this, in [0, 1].
    nms_iou : float
        Per-class non-maximum suppression: drop a box overlapping a better one of the same
        class by more than this intersection-over-union.
    max_detections : int
        At most this many boxes per image, best first.
    pre_nms_top_k : int
        Candidates (box, class) kept by score before NMS, bounding its cost.
    intra_op_threads : int
        CPU threads of one forward pass (2 on a 2-core robot computer).
    input_size_px : int or None
        Square network input side; None takes the backend default (NanoDet 416, darknet 608,
        yolo-onnx the export's own size).
    """

    score_threshold: float = 0.35
    nms_iou: float = 0.5
    max_detections: int = 100
    pre_nms_top_k: int = 1000
    intra_op_threads: int = 2
    input_size_px: int | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.score_threshold <= 1.0:
            raise InputError("score_threshold", f"must be in [0, 1], got {self.score_threshold}")
        if not 0.0 < self.nms_iou <= 1.0:
            raise InputError("nms_iou", f"must be in (0, 1], got {self.nms_iou}")
        if self.max_detections < 1 or self.pre_nms_top_k < 1:
            raise InputError("max_detections", "max_detections and pre_nms_top_k must be >= 1")
        if self.intra_op_threads < 1:
            raise InputError("intra_op_threads", f"must be >= 1, got {self.intra_op_threads}")
        if self.input_size_px is not None and (
            self.input_size_px < 32 or self.input_size_px % 32 != 0
        ):
            raise InputError("input_size_px", f"must be a multiple of 32, got {self.input_size_px}")


@runtime_checkable
class Detector(Protocol):
    """A COCO-style 2D object detector on RGB images."""

    name: str
    class_names: Sequence[str]
    config: DetectorConfig

    def detect(self, rgb: np.ndarray) -> list[Detection2D]:
        """Boxes in `rgb` ((H, W, 3) uint8, RGB), best score first, in source pixels."""
        ...


def nms_per_class(
    boxes: np.ndarray, scores: np.ndarray, class_ids: np.ndarray, iou_threshold: float
) -> np.ndarray:
    """Greedy non-maximum suppression within each class.

    Parameters
    ----------
    boxes : (N, 4) float, x0, y0, x1, y1 pixels
    scores : (N,) float
    class_ids : (N,) int
    iou_threshold : float
        A box is dropped when its IoU with a kept box of the same class exceeds this.

    Returns
    -------
    (K,) int64 indices of the kept boxes, best score first.
    """
    if len(boxes) == 0:
        return np.zeros(0, dtype=np.int64)
    b = np.asarray(boxes, dtype=np.float64)
    # Shift each class to its own region so one pass never mixes classes.
    span = float(np.max(b[:, 2:]) - min(float(np.min(b[:, :2])), 0.0)) + 1.0
    b = b + (np.asarray(class_ids, dtype=np.float64) * span)[:, None]
    areas = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)
    order = np.argsort(-np.asarray(scores), kind="stable")
    keep = []
    while order.size:
        i = order[0]
        keep.append(i)
        rest = order[1:]
        xx0 = np.maximum(b[i, 0], b[rest, 0])
        yy0 = np.maximum(b[i, 1], b[rest, 1])
        xx1 = np.minimum(b[i, 2], b[rest, 2])
        yy1 = np.minimum(b[i, 3], b[rest, 3])
        inter = np.clip(xx1 - xx0, 0, None) * np.clip(yy1 - yy0, 0, None)
        iou = inter / np.maximum(areas[i] + areas[rest] - inter, 1e-12)
        order = rest[iou <= iou_threshold]
    return np.asarray(keep, dtype=np.int64)


def select_candidates(
    class_scores: np.ndarray, config: DetectorConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cell, class) pairs scoring at least the threshold, the best `pre_nms_top_k` of them.

    Parameters
    ----------
    class_scores : (N, C) float, confidences in [0, 1]

    Returns
    -------
    cells (K,) int64, classes (K,) int64, scores (K,) float32.
    """
    cells, classes = np.nonzero(class_scores >= config.score_threshold)
    scores = class_scores[cells, classes].astype(np.float32)
    if scores.size > config.pre_nms_top_k:
        top = np.argpartition(-scores, config.pre_nms_top_k - 1)[: config.pre_nms_top_k]
        cells, classes, scores = cells[top], classes[top], scores[top]
    return cells, classes, scores


def to_detections(
    boxes_px: np.ndarray,
    scores: np.ndarray,
    class_ids: np.ndarray,
    class_names: Sequence[str],
    config: DetectorConfig,
) -> list[Detection2D]:
    """Per-class NMS, cap at `max_detections`, drop empty boxes, build Detection2D objects."""
    keep = nms_per_class(boxes_px, scores, class_ids, config.nms_iou)[: config.max_detections]
    out = []
    for i in keep:
        x0, y0, x1, y1 = (float(v) for v in boxes_px[i])
        if x1 <= x0 or y1 <= y0:
            continue  # clipped away entirely outside the image
        cid = int(class_ids[i])
        name = class_names[cid] if 0 <= cid < len(class_names) else f"class_{cid}"
        out.append(Detection2D((x0, y0, x1, y1), cid, name, float(scores[i])))
    return out


def _make_config(config: DetectorConfig | None, overrides: dict[str, Any]) -> DetectorConfig:
    base = config or DetectorConfig()
    fields = {f.name for f in dataclasses.fields(DetectorConfig)}
    unknown = sorted(set(overrides) - fields)
    if unknown:
        raise InputError("detector config", f"unknown option(s) {', '.join(unknown)}")
    return dataclasses.replace(base, **overrides)


def load_detector(
    name: str = DEFAULT_DETECTOR,
    path: str | Path | None = None,
    *,
    config: DetectorConfig | None = None,
    class_names: Sequence[str] | str | Path | None = None,
    weights: str | Path | None = None,
    **overrides: Any,
) -> Detector:
    """Build a detector backend by name.

    Parameters
    ----------
    name : "nanodet", "yolo-onnx" or "darknet"
    path : model file; ``nanodet`` defaults to the bundled ``models/nanodet.onnx``,
        ``yolo-onnx`` needs the ``.onnx``, ``darknet`` the ``.cfg``.
    config : DetectorConfig; keyword `overrides` replace its fields (``score_threshold=0.5``).
    class_names : the label list or a ``.names`` file; default the 80 COCO names.
    weights : darknet only, the ``.weights`` file (default: beside the cfg, same stem).

    Raises
    ------
    InputError for an unknown name or option, or a missing / unreadable model file.
    """
    cfg = _make_config(config, overrides)
    if name not in DETECTOR_NAMES:
        raise InputError("detector", f"unknown detector {name!r} (choose from {DETECTOR_NAMES})")
    if weights is not None and name != "darknet":
        raise InputError("weights", f"only the darknet detector takes a weights file, not {name}")
    names = _resolve_names(class_names)
    if name == "nanodet":
        from fallguard.models.nanodet import NanoDetDetector

        return NanoDetDetector(path, cfg, names)
    if path is None:
        raise InputError("detector", f"the {name} detector needs a model path")
    if name == "yolo-onnx":
        from fallguard.models.yolo_onnx import YoloOnnxDetector

        return YoloOnnxDetector(path, cfg, names)
    from fallguard.models.darknet import DarknetDetector

    return DarknetDetector(path, weights, cfg, names)


def _resolve_names(class_names: Sequence[str] | str | Path | None) -> tuple[str, ...]:
    from fallguard.models.labels import coco_names, read_names

    if class_names is None:
        return coco_names()
    if isinstance(class_names, str | Path):
        return tuple(read_names(class_names))
    return tuple(class_names)
