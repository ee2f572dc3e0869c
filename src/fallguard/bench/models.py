"""Model speed: NanoDet per 640x480 frame, the classifier per crop, YOLOv3-spp 608 (OpenCV).

Targets on the project's 2-core machine: NanoDet <= 25 ms per frame (pre-processing, forward
and decoding), classifier <= 10 ms per crop. YOLOv3-spp (the paper's detector) runs on
Debian darknet's real cfg with generated weights of the right size: its cost does not depend
on the weight values, its detections are meaningless.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

DESCRIPTION = "NanoDet, EfficientNet-Lite0 and YOLOv3-spp (OpenCV DNN) timings"
NANODET_TARGET_MS = 25.0
CLASSIFIER_TARGET_MS = 10.0
BATCH = 5
DARKNET_CFG = Path("/usr/share/darknet/cfg/yolov3-spp.cfg")
DARKNET_INPUT_PX = 608


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--darknet-cfg", type=Path, default=DARKNET_CFG, help="darknet cfg to time")
    parser.add_argument(
        "--darknet-repeats", type=int, default=5, help="timed YOLOv3-spp frames (slow)"
    )
    parser.add_argument("--no-darknet", action="store_true", help="skip the darknet model")


def run(args: argparse.Namespace) -> dict[str, Any]:
    import cv2
    import onnxruntime as ort

    from fallguard.bench._timing import measurement, report, time_ms
    from fallguard.models.classifier import Classifier
    from fallguard.models.detector import DetectorConfig, load_detector
    from fallguard.models.nanodet import NanoDetDetector, preprocess_nanodet
    from fallguard.models.sample_images import chelsea_frame

    repeats, warmup, threads = args.repeats, args.warmup, args.threads
    framed = chelsea_frame()
    frame = framed.rgb
    x0, y0, x1, y1 = framed.photo_box_px
    crop = frame[y0:y1, x0:x1].copy()
    results = []

    det = load_detector("nanodet", config=DetectorConfig(intra_op_threads=threads))
    assert isinstance(det, NanoDetDetector)  # its session and input are timed below
    results.append(
        measurement(
            f"nanodet detect ({det.precision}), 640x480 frame (pre+fwd+decode)",
            time_ms(lambda: det.detect(frame), repeats, warmup),
            NANODET_TARGET_MS,
        )
    )
    blob, _ = preprocess_nanodet(frame, det.input_hw, det.letterbox_input)
    results.append(
        measurement(
            f"nanodet forward only ({det.precision}, 416x416)",
            time_ms(lambda: det.session.run(None, {det.input_name: blob}), repeats, warmup),
        )
    )

    clf = Classifier(intra_op_threads=threads)
    results.append(
        measurement(
            f"efficientnet-lite0 classify ({clf.precision}), 1 crop",
            time_ms(lambda: clf.classify(crop), repeats, warmup),
            CLASSIFIER_TARGET_MS,
        )
    )
    batch = [crop] * BATCH
    results.append(
        measurement(
            f"efficientnet-lite0 classify_batch ({clf.precision}) of {BATCH}, per crop",
            time_ms(lambda: clf.classify_batch(batch), repeats, warmup),
            CLASSIFIER_TARGET_MS,
            per=BATCH,
        )
    )

    what = f"darknet {args.darknet_cfg.stem} {DARKNET_INPUT_PX}, OpenCV DNN (gen. weights)"
    if args.no_darknet:
        results.append({"what": what, "skipped": "--no-darknet"})
    elif not args.darknet_cfg.is_file():
        results.append({"what": what, "skipped": f"{args.darknet_cfg} absent (apt darknet)"})
    else:
        results.append(_time_darknet(args, what, frame, threads))
    return report(
        "models",
        results,
        onnxruntime=ort.__version__,
        opencv=cv2.__version__,
        threads=threads,
    )


def _time_darknet(
    args: argparse.Namespace, what: str, frame: np.ndarray, threads: int
) -> dict[str, Any]:
    import cv2

    from fallguard.bench._timing import measurement, time_ms
    from fallguard.models.darknet import DarknetDetector
    from fallguard.models.darknet_cfg import write_generated_weights
    from fallguard.models.detector import DetectorConfig

    cv2.setNumThreads(threads)
    with tempfile.TemporaryDirectory(prefix="fallguard-bench-") as tmp:
        weights = write_generated_weights(args.darknet_cfg, Path(tmp) / "generated.weights")
        det = DarknetDetector(
            args.darknet_cfg, weights, DetectorConfig(input_size_px=DARKNET_INPUT_PX)
        )
        timing = time_ms(lambda: det.detect(frame), args.darknet_repeats, min(args.warmup, 1))
    return measurement(what, timing)
