"""NanoDet (COCO, 80 classes) through onnxruntime: the bundled default detector.

The network (``models/nanodet.onnx``, built by tools/build_nanodet_onnx.py) takes a
1x3x416x416 float32 BGR image normalized per channel, and has two outputs per stride
8, 16 and 32, cells in row-major order (y, then x):

- class scores ``[1, cells, 80]``, already sigmoid (0..1);
- box sides ``[1, cells, 44]``: for left, top, right, bottom (in that order) 11 logits of a
  distribution over distances 0..10 (generalized focal loss). The distance is the softmax
  expectation times the stride, measured from the cell centre.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from fallguard.errors import InputError
from fallguard.models._image import BoxMapping, check_rgb, letterbox, resize_plain
from fallguard.models._onnx import make_session
from fallguard.models.paths import (
    DEFAULT_NANODET_PRECISION,
    bundled_model,
    existing_file,
    precision_file,
    resolve_precision,
)
from fallguard.models.postprocess import DetectorConfig, select_candidates, to_detections
from fallguard.models.types import Detection2D

NANODET_FILE = "nanodet.onnx"
NANODET_INPUT_PX = 416
MEAN_BGR = np.array([103.53, 116.28, 123.675], dtype=np.float32)
STD_BGR = np.array([57.375, 57.12, 58.395], dtype=np.float32)
_MEAN_BGR_TUPLE = tuple(float(v) for v in MEAN_BGR)
_INV_STD_BGR = (1.0 / STD_BGR).astype(np.float32).reshape(1, 3, 1, 1)
REG_BINS = 11  # distances 0..10 strides
N_SIDES = 4
CELL_CENTER_OFFSET = 0.5  # box sides are measured from the cell centre
# Letterbox padding: the mean colour, i.e. zero after normalization (RGB order).
PAD_RGB = (124, 116, 104)
# Letterbox scores the test photos higher than a plain stretch (the comparison is in
# tools/README.md), so it is the default.
DEFAULT_LETTERBOX = True


def preprocess_nanodet(
    rgb: np.ndarray, size_hw: tuple[int, int], letterbox_input: bool
) -> tuple[np.ndarray, BoxMapping]:
    """RGB uint8 (H, W, 3) -> network blob (1, 3, h, w) float32 BGR normalized, and mapping."""
    if letterbox_input:
        img, mapping = letterbox(rgb, size_hw, PAD_RGB)
    else:
        img, mapping = resize_plain(rgb, size_hw)
    # blobFromImage swaps RGB -> BGR, subtracts the (BGR-ordered) mean and transposes to
    # NCHW in one C++ pass, cheaper than the same steps in numpy (`fallguard bench models`).
    blob: np.ndarray = cv2.dnn.blobFromImage(
        img, 1.0, mean=_MEAN_BGR_TUPLE, swapRB=True, crop=False
    )
    blob *= _INV_STD_BGR
    return blob, mapping


def decode_level(
    cls: np.ndarray,
    reg: np.ndarray,
    stride_px: float,
    grid_w: int,
    config: DetectorConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Candidates of one stride level.

    Parameters
    ----------
    cls : (cells, C) float32 sigmoid scores
    reg : (cells, 4 * REG_BINS) float32 side logits
    stride_px : cell size in network-input pixels
    grid_w : cells per row

    Returns
    -------
    boxes (K, 4) x0, y0, x1, y1 in network pixels, scores (K,), class ids (K,).
    """
    cells, classes, scores = select_candidates(cls, config)
    if cells.size == 0:
        return np.zeros((0, 4), np.float32), scores, classes
    logits = reg[cells].reshape(-1, N_SIDES, REG_BINS)
    logits = logits - logits.max(axis=2, keepdims=True)
    prob = np.exp(logits)
    prob /= prob.sum(axis=2, keepdims=True)
    dist = (prob @ np.arange(REG_BINS, dtype=np.float32)) * stride_px  # (K, 4) l, t, r, b
    cx = (cells % grid_w + CELL_CENTER_OFFSET) * stride_px
    cy = (cells // grid_w + CELL_CENTER_OFFSET) * stride_px
    boxes = np.stack([cx - dist[:, 0], cy - dist[:, 1], cx + dist[:, 2], cy + dist[:, 3]], 1)
    return boxes.astype(np.float32), scores, classes


class NanoDetDetector:
    """NanoDet on onnxruntime, implementing the `Detector` protocol.

    Parameters
    ----------
    path : the ONNX file; None takes the bundled ``models/nanodet.onnx``.
    config : DetectorConfig (``input_size_px`` other than 416 is refused: the graph is fixed).
    class_names : labels of the 80 outputs.
    letterbox_input : keep the aspect ratio with padding instead of stretching.
    precision : "float32" or "int8": which bundled file when `path` is None; "bfloat16":
        the float32 file (or `path`) on OpenVINO with bfloat16 inference.
    """

    name = "nanodet"

    def __init__(
        self,
        path: str | Path | None = None,
        config: DetectorConfig | None = None,
        class_names: Sequence[str] | None = None,
        letterbox_input: bool = DEFAULT_LETTERBOX,
        precision: str = DEFAULT_NANODET_PRECISION,
    ) -> None:
        from fallguard.models.labels import coco_names

        precision = resolve_precision(precision)
        if precision == "mixed":
            raise InputError("precision", "mixed is the classifier's; NanoDet runs bfloat16")
        self.precision = precision
        if path is None:
            self.path = bundled_model(precision_file(NANODET_FILE, precision))
        else:
            self.path = existing_file(path, "model")
        self.config = config or DetectorConfig()
        self.class_names = tuple(class_names) if class_names is not None else coco_names()
        self.letterbox_input = letterbox_input
        if self.config.input_size_px not in (None, NANODET_INPUT_PX):
            raise InputError("input_size_px", f"NanoDet's graph is fixed at {NANODET_INPUT_PX}")
        self.session = make_session(
            self.path,
            self.config.intra_op_threads,
            allow_spinning=self.config.allow_spinning,
            precision=precision,
        )
        inp = self.session.get_inputs()[0]
        self.input_name = inp.name
        self.input_hw = (NANODET_INPUT_PX, NANODET_INPUT_PX)
        self._levels = self._match_outputs()

    def _match_outputs(self) -> list[tuple[int, int, float, int]]:
        """(cls output index, reg output index, stride, grid width) per level, by shape."""
        by_cells: dict[int, dict[str, int]] = {}
        for i, out in enumerate(self.session.get_outputs()):
            shape = out.shape
            if len(shape) != 3 or not isinstance(shape[1], int):
                raise InputError(self.path, f"unexpected NanoDet output {out.name} {shape}")
            kind = "reg" if shape[2] == N_SIDES * REG_BINS else "cls"
            if kind == "cls" and shape[2] != len(self.class_names):
                raise InputError(
                    self.path, f"{shape[2]} class scores but {len(self.class_names)} names"
                )
            by_cells.setdefault(shape[1], {})[kind] = i
        levels = []
        for cells, pair in sorted(by_cells.items(), reverse=True):
            grid = round(cells**0.5)
            if grid * grid != cells or set(pair) != {"cls", "reg"}:
                raise InputError(self.path, f"cannot pair NanoDet outputs with {cells} cells")
            levels.append((pair["cls"], pair["reg"], self.input_hw[1] / grid, grid))
        return levels

    def detect(self, rgb: np.ndarray) -> list[Detection2D]:
        """Boxes in `rgb` ((H, W, 3) uint8 RGB), best first, in source pixels."""
        check_rgb(rgb)
        blob, mapping = preprocess_nanodet(rgb, self.input_hw, self.letterbox_input)
        outs = self.session.run(None, {self.input_name: blob})
        all_boxes, all_scores, all_ids = [], [], []
        for cls_i, reg_i, stride, grid in self._levels:
            b, s, c = decode_level(outs[cls_i][0], outs[reg_i][0], stride, grid, self.config)
            all_boxes.append(b)
            all_scores.append(s)
            all_ids.append(c)
        boxes = mapping.to_source(np.concatenate(all_boxes))
        return to_detections(
            boxes,
            np.concatenate(all_scores),
            np.concatenate(all_ids),
            self.class_names,
            self.config,
        )
