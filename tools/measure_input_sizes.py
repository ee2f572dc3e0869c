"""Measure smaller network inputs against the bundled defaults: cheaper, but do they agree?

Both bundled graphs compute at other input sizes once their few fixed sizes are changed:

- NanoDet (416): the four bilinear upsamplings of its feature pyramid carry their output
  sizes as constants (13, 26, 52 cells); scaled by S / 416, the network runs at any S that
  is a multiple of 32 (its reshapes flatten with -1). The decoding takes each level's
  grid from the output shapes.
- NanoDet fitted to the image's aspect (``--fitted-pad``): the same scale as the square
  416 letterbox, but only as much padding as the rounding to 32 needs (and at least the
  given rows): a 640x480 frame runs at 320 x 416, a quarter fewer cells.
- EfficientNet-Lite0 (224): only the input's spatial dims are fixed. Its "same" paddings
  are constants computed for 224, and for every even size they are the same (k - 1 at
  stride 1, k - 2 at stride 2), so at multiples of 32 the graph is the network at S.

Each variant is checked as ``fallguard eval quantization`` checks INT8 (the same image
set and crops, the same thresholds): detector boxes F1 at IoU 0.5 against the 416 boxes
(>= 0.97 to pass), classifier top-1 and chosen-category agreement against 224 on the
pipeline's crops (>= 0.95 top-1), for all crops and for the crops no larger than the
variant's input (the ones the 224 input only upsamples). Times: median CPU ms of one
detector frame and of a batch of ``max_objects`` crops, variants interleaved.

Run from the repository root::

    .venv/bin/python tools/measure_input_sizes.py [--detector 320 384] [--classifier 160 192]
        [--fitted-pad 0 40]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import onnx
from onnx import numpy_helper

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from fallguard.eval.quantization import (  # noqa: E402
    CLASSIFIER_MIN_TOP1,
    DETECTOR_MIN_F1,
    agreement_images,
    classifier_agreement,
    detector_agreement,
    pipeline_crops,
)
from fallguard.models._onnx import make_session  # noqa: E402
from fallguard.models.classifier import Classifier  # noqa: E402
from fallguard.models.detector import load_detector  # noqa: E402
from fallguard.models.nanodet import NANODET_INPUT_PX, NanoDetDetector  # noqa: E402
from fallguard.models.paths import models_dir  # noqa: E402
from fallguard.pipeline.config import PipelineConfig  # noqa: E402

#: Name part of the NanoDet initializers that hold an upsampling's output (h, w).
RESIZE_SIZES = "ResizeBilinear_hw"
THREADS = 2  # as the pipeline loads its models
TIMED_RUNS = 15


def nanodet_at(size_px: int, folder: Path, width_px: int | None = None) -> Path:
    """The bundled NanoDet graph at a ``size_px`` x ``width_px`` input (default square;
    both multiples of 32, module doc), written in `folder`."""
    hw_px = (size_px, width_px or size_px)
    model = onnx.load(str(models_dir() / "nanodet.onnx"))
    for init in model.graph.initializer:
        if RESIZE_SIZES in init.name:
            hw = numpy_helper.to_array(init)
            scaled = (hw * np.array(hw_px) // NANODET_INPUT_PX).astype(hw.dtype)
            init.CopyFrom(numpy_helper.from_array(scaled, init.name))
    for axis, n in zip((2, 3), hw_px, strict=True):
        model.graph.input[0].type.tensor_type.shape.dim[axis].dim_value = n
    for out in model.graph.output:  # cells per level follow the size
        del out.type.tensor_type.shape.dim[:]
    del model.graph.value_info[:]  # shapes inferred for 416
    path = folder / f"nanodet_{hw_px[0]}x{hw_px[1]}.onnx"
    onnx.save(model, str(path))
    return path


def fitted_input_hw(image_hw: tuple[int, int], pad_px: int) -> tuple[int, int]:
    """The NanoDet input that holds `image_hw` letterboxed at the 416 input's scale with at
    least `pad_px` rows or columns of padding in all, each side a multiple of 32 (at most
    416): 640x480 -> 320 x 416 with no extra padding (the square pads 104 rows)."""
    scale = NANODET_INPUT_PX / max(image_hw)
    return tuple(  # type: ignore[return-value]
        min(NANODET_INPUT_PX, -(-(round(n * scale) + pad_px) // 32) * 32) for n in image_hw
    )


class FittedDetector:
    """NanoDet whose input follows each image's aspect (`fitted_input_hw`): the bundled
    decoding on a graph per input shape, made on first use."""

    def __init__(self, folder: Path, score_threshold: float, pad_px: int) -> None:
        self.folder, self.pad_px = folder, pad_px
        self.det = load_detector("nanodet", score_threshold=score_threshold)
        assert isinstance(self.det, NanoDetDetector)
        self.square_levels = list(self.det._levels)
        self.variants: dict[tuple[int, int], Any] = {}

    def detect(self, rgb: np.ndarray) -> Any:
        hw = fitted_input_hw(rgb.shape[:2], self.pad_px)
        if hw not in self.variants:
            path = nanodet_at(hw[0], self.folder, hw[1])
            self.variants[hw] = make_session(path, THREADS, allow_spinning=False)
        self.det.session, self.det.input_hw = self.variants[hw], hw
        # the square graph's levels in order of stride (8, 16, 32); rows run along x
        self.det._levels = [
            (c, r, stride, hw[1] // int(stride)) for c, r, stride, _ in self.square_levels
        ]
        return self.det.detect(rgb)


def classifier_at(size_px: int, folder: Path) -> Path:
    """The bundled EfficientNet-Lite0 with its input at ``size_px`` (module doc)."""
    model = onnx.load(str(models_dir() / "efficientnet_lite0.onnx"))
    for axis in (2, 3):
        model.graph.input[0].type.tensor_type.shape.dim[axis].dim_value = size_px
    del model.graph.value_info[:]  # shapes inferred for 224
    path = folder / f"efficientnet_lite0_{size_px}.onnx"
    onnx.save(model, str(path))
    return path


def detector_variant(path: Path, size_px: int, score_threshold: float) -> NanoDetDetector:
    """A NanoDetDetector running the graph at `path` at ``size_px``: the bundled one's
    decoding, with each level's stride and grid from the variant's output shapes."""
    det = load_detector("nanodet", score_threshold=score_threshold)
    assert isinstance(det, NanoDetDetector)
    det.session = make_session(path, THREADS, allow_spinning=False)
    det.input_hw = (size_px, size_px)
    blank = np.zeros((1, 3, size_px, size_px), np.float32)
    outs = det.session.run(None, {det.input_name: blank})
    levels = []
    for cls_i, reg_i, _, _ in det._levels:
        grid = round(outs[cls_i].shape[1] ** 0.5)
        levels.append((cls_i, reg_i, size_px / grid, grid))
    det._levels = levels
    return det


def cpu_ms(fns: dict[str, Callable[[], object]]) -> dict[str, float]:
    """Median CPU ms of each function, run interleaved ``TIMED_RUNS`` times."""
    for fn in fns.values():
        fn()
    samples: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(TIMED_RUNS):
        for k, fn in fns.items():
            c0 = time.process_time()
            fn()
            samples[k].append((time.process_time() - c0) * 1e3)
    return {k: statistics.median(v) for k, v in samples.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--detector", type=int, nargs="*", default=[320, 352, 384])
    parser.add_argument("--classifier", type=int, nargs="*", default=[128, 160, 192])
    parser.add_argument(
        "--fitted-pad",
        type=int,
        nargs="*",
        default=[0, 40, 72],
        help="NanoDet inputs fitted to each image's aspect, with this padding at least",
    )
    args = parser.parse_args()
    cfg = PipelineConfig()
    images = agreement_images()
    crops = pipeline_crops(images, cfg)
    frame = images[0].rgb
    batch = crops[: cfg.naming.max_objects]
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="fallguard-sizes-") as tmp:
        ref_det = load_detector(
            "nanodet", score_threshold=cfg.detector_score_threshold, intra_op_threads=THREADS
        )
        dets = {
            s: detector_variant(nanodet_at(s, Path(tmp)), s, cfg.detector_score_threshold)
            for s in args.detector
        }
        times = cpu_ms(
            {
                str(NANODET_INPUT_PX): lambda: ref_det.detect(frame),
                **{str(s): (lambda d=d: d.detect(frame)) for s, d in dets.items()},
            }
        )
        for s, det in dets.items():
            a = detector_agreement(ref_det, det, images)
            by_kind = {
                kind: round(
                    detector_agreement(
                        ref_det, det, [i for i in images if i.name.startswith(kind)]
                    ).f1,
                    3,
                )
                for kind in ("sim", "real", "photo")
            }
            rows.append(
                {
                    "what": f"NanoDet {s} vs {NANODET_INPUT_PX}",
                    "f1": round(a.f1, 3),
                    "by_kind": by_kind,
                    "passes": a.f1 >= DETECTOR_MIN_F1,
                    "cpu_ms": round(times[str(s)], 1),
                    "reference_cpu_ms": round(times[str(NANODET_INPUT_PX)], 1),
                }
            )
        for pad in args.fitted_pad:
            fitted = FittedDetector(Path(tmp), cfg.detector_score_threshold, pad)
            a = detector_agreement(ref_det, fitted, images)
            rows.append(
                {
                    "what": f"NanoDet fitted to the aspect (>= {pad} px padding) vs square",
                    "inputs": sorted(fitted.variants),
                    "f1": round(a.f1, 3),
                    "passes": a.f1 >= DETECTOR_MIN_F1,
                }
            )
        ref_clf = Classifier(intra_op_threads=THREADS, allow_spinning=False)
        clfs = {
            s: Classifier(classifier_at(s, Path(tmp)), intra_op_threads=THREADS)
            for s in args.classifier
        }
        times = cpu_ms(
            {
                str(ref_clf.input_size_px): lambda: ref_clf.classify_batch(batch),
                **{str(s): (lambda c=c: c.classify_batch(batch)) for s, c in clfs.items()},
            }
        )
        for s, clf in clfs.items():
            small = [c for c in crops if max(c.shape[:2]) <= s]
            every = classifier_agreement(ref_clf, clf, crops, cfg.naming)
            few = classifier_agreement(ref_clf, clf, small, cfg.naming)
            rows.append(
                {
                    "what": f"EfficientNet-Lite0 {s} vs {ref_clf.input_size_px}",
                    "crops": every.crops,
                    "top1": round(every.top1, 3),
                    "category": round(every.category, 3),
                    f"crops_up_to_{s}px": few.crops,
                    "top1_small": round(few.top1, 3),
                    "category_small": round(few.category, 3),
                    "passes": every.top1 >= CLASSIFIER_MIN_TOP1,
                    "cpu_ms": round(times[str(s)], 1),
                    "reference_cpu_ms": round(times[str(ref_clf.input_size_px)], 1),
                }
            )
    for row in rows:
        print(row)


if __name__ == "__main__":
    main()
