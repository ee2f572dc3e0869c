"""ImageNet classifier (EfficientNet-Lite, 1000 classes) through onnxruntime.

Names the objects of the depth path from their color crops. The bundled model is
``models/efficientnet_lite0.onnx`` (built by tools/build_efficientnet_onnx.py): input
``images`` [N, 3, S, S] float32 RGB scaled as (x - 127) / 128, S = 224 for Lite0; output
``logits`` [N, 1000] in the sorted-WordNet-id order of ``data/imagenet_classes.tsv``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from fallguard.errors import InputError
from fallguard.models._image import check_rgb
from fallguard.models._onnx import make_session
from fallguard.models._openvino import OpenVinoSession
from fallguard.models.labels import ImageNetClass, imagenet_classes
from fallguard.models.paths import (
    DEFAULT_CLASSIFIER_PRECISION,
    bundled_model,
    existing_file,
    precision_file,
    resolve_precision,
)
from fallguard.models.types import Classification

#: The precision that runs bfloat16 and re-runs the unsure crops in float32.
MIXED = "mixed"
BFLOAT16 = "bfloat16"
#: mixed: crops whose top two probabilities differ by less are run again in float32.
#: Chosen on the calibration crops (tools/choose_rerun_margin.py, models/README.md): the
#: bfloat16 top-1 disagreements with float32 are near-ties (31 of 32 under 0.06); 0.02
#: re-runs a fifth of the crops for 0.987 agreement there.
MIXED_RERUN_MARGIN = 0.02

CLASSIFIER_FILES = {
    "efficientnet-lite0": "efficientnet_lite0.onnx",
    "efficientnet-lite1": "efficientnet_lite1.onnx",
    "efficientnet-lite2": "efficientnet_lite2.onnx",
}
DEFAULT_CLASSIFIER = "efficientnet-lite0"
PIXEL_MEAN = 127.0  # EfficientNet-Lite's input scaling: (x - 127) / 128
PIXEL_SCALE = 128.0
DEFAULT_TOP_K = 5


def _resize(img: np.ndarray, size_wh: tuple[int, int]) -> np.ndarray:
    shrink = size_wh[0] < img.shape[1] or size_wh[1] < img.shape[0]
    interp = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    return cv2.resize(img, size_wh, interpolation=interp)


def preprocess_crops(
    crops: Sequence[np.ndarray], size_px: int, center_crop: bool = False
) -> np.ndarray:
    """RGB uint8 crops (each (H, W, 3)) -> (N, 3, size, size) float32 network batch.

    ``center_crop=False`` stretches the whole crop to the square (keeps everything the depth
    path cut out; it scored higher on the test photos); ``True`` resizes the shorter side to
    `size_px` and cuts the centre square (ImageNet's evaluation protocol).
    """
    batch = np.empty((len(crops), 3, size_px, size_px), dtype=np.float32)
    for i, crop in enumerate(crops):
        check_rgb(crop, f"crop {i}")
        if center_crop:
            h, w = crop.shape[:2]
            s = size_px / min(h, w)
            r = _resize(crop, (max(size_px, round(w * s)), max(size_px, round(h * s))))
            y0, x0 = (r.shape[0] - size_px) // 2, (r.shape[1] - size_px) // 2
            img = r[y0 : y0 + size_px, x0 : x0 + size_px]
        else:
            img = _resize(crop, (size_px, size_px))
        batch[i] = ((img.astype(np.float32) - PIXEL_MEAN) / PIXEL_SCALE).transpose(2, 0, 1)
    return batch


def _check_name(name: str) -> None:
    if name not in CLASSIFIER_FILES:
        choices = ", ".join(CLASSIFIER_FILES)
        raise InputError("classifier", f"unknown classifier {name!r} (choose from {choices})")


def softmax(logits: np.ndarray) -> np.ndarray:
    """Row-wise softmax of (N, C) logits, float64 for stable small probabilities."""
    z = np.asarray(logits, dtype=np.float64)
    z = z - z.max(axis=1, keepdims=True)
    e = np.exp(z)
    p: np.ndarray = e / e.sum(axis=1, keepdims=True)
    return p


class Classifier:
    """ImageNet classifier on crops.

    Parameters
    ----------
    path : ONNX file; None takes the bundled model of `name`.
    name : "efficientnet-lite0" (bundled), "efficientnet-lite1" or "efficientnet-lite2"
        (if built with tools/build_efficientnet_onnx.py --variant).
    intra_op_threads : CPU threads of one forward pass.
    center_crop : see `preprocess_crops`.
    allow_spinning : idle onnxruntime threads busy-wait between runs (see
        `fallguard.models._onnx.make_session`).
    precision : "float32" or "int8": which bundled file of `name` when `path` is None
        (only Lite0 is quantized, by tools/quantize_models.py); "bfloat16": the float32
        file (or `path`) on OpenVINO with bfloat16 inference; "mixed": bfloat16, and the
        crops whose two most probable classes lie within `rerun_margin` run again in
        float32 (onnxruntime); "auto": mixed on a CPU with native bfloat16, else float32.
    rerun_margin : see "mixed" (a probability difference).
    """

    def __init__(
        self,
        path: str | Path | None = None,
        name: str = DEFAULT_CLASSIFIER,
        intra_op_threads: int = 2,
        center_crop: bool = False,
        allow_spinning: bool = True,
        precision: str = DEFAULT_CLASSIFIER_PRECISION,
        rerun_margin: float = MIXED_RERUN_MARGIN,
    ) -> None:
        _check_name(name)
        precision = resolve_precision(precision, reduced=MIXED)
        self.precision = precision
        if path is None:
            self.path = bundled_model(precision_file(CLASSIFIER_FILES[name], precision))
        else:
            self.path = existing_file(path, "classifier model")
        self.name = name
        self.center_crop = center_crop
        self.classes: tuple[ImageNetClass, ...] = imagenet_classes()
        mixed = precision == MIXED
        self.session = make_session(
            self.path,
            intra_op_threads,
            allow_spinning=allow_spinning,
            precision=BFLOAT16 if mixed else precision,
        )
        # mixed: the float32 session that runs the unsure crops again.
        self.check_session = (
            make_session(self.path, intra_op_threads, allow_spinning=allow_spinning)
            if mixed
            else None
        )
        self.rerun_margin = rerun_margin
        inp = self.session.get_inputs()[0]
        shape = inp.shape
        if len(shape) != 4 or shape[1] != 3 or not isinstance(shape[2], int):
            raise InputError(self.path, f"expected an [N, 3, S, S] image input, got {shape}")
        self.input_name = inp.name
        self.input_size_px = int(shape[2])
        n_out = self.session.get_outputs()[0].shape[-1]
        if n_out != len(self.classes):
            raise InputError(self.path, f"{n_out} outputs but {len(self.classes)} ImageNet names")

    def probabilities(self, crops: Sequence[np.ndarray]) -> np.ndarray:
        """(N, 1000) float64 class probabilities of the crops, one batched call (mixed:
        a second, float32 one on the crops whose two most probable classes are within
        ``rerun_margin``)."""
        if len(crops) == 0:
            return np.zeros((0, len(self.classes)))
        batch = preprocess_crops(crops, self.input_size_px, self.center_crop)
        probs = softmax(self.session.run(None, {self.input_name: batch})[0])
        if self.check_session is not None:
            top2 = np.partition(probs, -2, axis=1)[:, -2:]
            unsure = np.flatnonzero(top2[:, 1] - top2[:, 0] < self.rerun_margin)
            if len(unsure):
                logits = self.check_session.run(None, {self.input_name: batch[unsure]})[0]
                probs[unsure] = softmax(logits)
        return probs

    def warm_up(self, max_batch: int) -> None:
        """Run every batch size from 1 to `max_batch` once on blank input in the OpenVINO
        session (bfloat16 and mixed precision; nothing to do on onnxruntime alone).

        OpenVINO prepares its kernels for an input shape on the first inference of that
        shape: 28-45 ms more than later runs, per batch size, on the 2-core Xeon of the
        README, paid in a frame unless done here (about 12 MB of memory per batch size).
        onnxruntime's first run of a shape costs 3-8 ms more than the next: not worth the
        memory kept."""
        if not isinstance(self.session, OpenVinoSession):
            return
        s = self.input_size_px
        for n in range(1, max(1, int(max_batch)) + 1):
            self.session.run(None, {self.input_name: np.zeros((n, 3, s, s), np.float32)})

    def classify_batch(
        self, crops: Sequence[np.ndarray], top_k: int = DEFAULT_TOP_K
    ) -> list[list[Classification]]:
        """Top-k labels of each crop (RGB uint8 (H, W, 3)), most probable first."""
        if top_k < 1:
            raise InputError("top_k", f"must be >= 1, got {top_k}")
        probs = self.probabilities(crops)
        k = min(top_k, probs.shape[1])
        results = []
        for p in probs:
            top = np.argsort(-p, kind="stable")[:k]
            results.append([self._label(int(i), float(p[i])) for i in top])
        return results

    def classify(self, rgb_crop: np.ndarray, top_k: int = DEFAULT_TOP_K) -> list[Classification]:
        """Top-k labels of one crop (RGB uint8 (H, W, 3)), most probable first."""
        return self.classify_batch([rgb_crop], top_k)[0]

    def _label(self, index: int, probability: float) -> Classification:
        c = self.classes[index]
        return Classification(c.name, c.wordnet_id, probability, c.index)


def load_classifier(
    name: str = DEFAULT_CLASSIFIER, path: str | Path | None = None, **options: object
) -> Classifier:
    """Factory by name (and optional path); `options` go to `Classifier`."""
    try:
        return Classifier(path, name, **options)  # type: ignore[arg-type]
    except TypeError as exc:
        raise InputError("classifier options", str(exc)) from exc
