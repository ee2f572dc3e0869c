"""Agreement of the reduced-precision models with their float32 originals.

    fallguard eval quantization [--precision int8|bfloat16|mixed ...] [--json OUT]

The reduced precisions are the INT8 files (``models/*.int8.onnx``, built by
``tools/quantize_models.py``), bfloat16 inference of the float32 files on OpenVINO
(CPUs with native bfloat16), and the classifier's mixed precision (bfloat16, the unsure
crops again in float32). Each is kept as a default only when it agrees with float32 on
a fixed image set that the INT8 calibration did not see:

- detector: F1 of the INT8 boxes against the float32 boxes (same class, IoU >= 0.5, one
  to one, greedy by IoU), at the pipeline's score threshold, over simulated frames, the
  shared real frames and the test photos; passes at ``DETECTOR_MIN_F1``;
- classifier: top-1 agreement on the crops the pipeline makes (every depth object of the
  frames with depth, cut as the naming stage cuts it), and the agreement of the chosen
  category (the naming vote); passes at ``CLASSIFIER_MIN_TOP1``.

:func:`calibration_frames` is the disjoint set the quantization is calibrated on.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fallguard.errors import InputError

DESCRIPTION = "INT8 / bfloat16 models against float32: detector box F1, classifier top-1"
#: The precisions checked against float32.
REDUCED_PRECISIONS = ("int8", "bfloat16", "mixed")
DETECTOR_MIN_F1 = 0.97
CLASSIFIER_MIN_TOP1 = 0.95
MATCH_IOU = 0.5
#: Simulated frames of the agreement set: the paper scene and these clutter seeds.
AGREEMENT_SEEDS = tuple(range(5000, 5016))
#: Simulated frames the quantization is calibrated on (disjoint from the above).
CALIBRATION_SEEDS = tuple(range(7000, 7024))
#: Shared real folders: the annotated ones are in the agreement set, mOSD calibrates.
AGREEMENT_FOLDERS = ("pcl_floor", "tum", "nyu_living", "realsense_d415")
CALIBRATION_FOLDERS = ("mosd",)
#: Test photos of Debian's darknet package (the detector tests' photos) when installed.
DARKNET_PHOTOS = Path("/usr/share/darknet/data")


@dataclass
class NamedImage:
    """One image of a set: its name, (H, W, 3) uint8 RGB, and the Frame when it has depth."""

    name: str
    rgb: np.ndarray
    frame: Any = None


def _sim_images(seeds: Sequence[int], with_paper: bool) -> Iterator[NamedImage]:
    from fallguard.sim import NoiseModel, paper_scene, random_scene, render

    if with_paper:
        frame, _ = render(paper_scene(), noise=NoiseModel(), seed=0)
        yield NamedImage("sim paper scene", frame.color, frame)
    for seed in seeds:
        frame, _ = render(random_scene(seed), noise=NoiseModel(), seed=seed)
        yield NamedImage(f"sim random {seed}", frame.color, frame)


def _real_images(data: Path, folders: Sequence[str]) -> Iterator[NamedImage]:
    from fallguard.eval.real_floor import ANNOTATIONS_FILE, read_annotations
    from fallguard.io.sources import open_source

    for name in folders:
        folder = data / name
        if not folder.is_dir():
            continue
        camera, scale = None, None
        if (folder / ANNOTATIONS_FILE).is_file():
            ann = read_annotations(folder)
            camera, scale = ann.intrinsics, ann.depth_scale_m
        for frame in open_source(folder, camera=camera, depth_scale_m=scale).iter_frames():
            yield NamedImage(f"real {name} {frame.frame_id}", frame.color, frame)


def _photos() -> Iterator[NamedImage]:
    from fallguard.io.images import read_color
    from fallguard.models.sample_images import chelsea_frame, coffee_frame

    yield NamedImage("photo chelsea", chelsea_frame().rgb)
    yield NamedImage("photo coffee", coffee_frame().rgb)
    for path in sorted(DARKNET_PHOTOS.glob("*.jpg")) if DARKNET_PHOTOS.is_dir() else []:
        yield NamedImage(f"photo {path.name}", read_color(path))


def agreement_images(data: Path | None = None) -> list[NamedImage]:
    """The fixed agreement set (module doc); real folders of `data` that are absent are left
    out (``data``: the shared data folder, default that of ``fallguard eval floors``)."""
    from fallguard.eval.real_floor import DEFAULT_DATA

    data = DEFAULT_DATA if data is None else data
    out = list(_sim_images(AGREEMENT_SEEDS, with_paper=True))
    out += _real_images(data, AGREEMENT_FOLDERS)
    out += _photos()
    return out


def calibration_images(data: Path | None = None) -> list[NamedImage]:
    """The calibration set: simulated clutter and the mOSD frames (disjoint from the
    agreement set)."""
    from fallguard.eval.real_floor import DEFAULT_DATA

    data = DEFAULT_DATA if data is None else data
    return list(_sim_images(CALIBRATION_SEEDS, with_paper=False)) + list(
        _real_images(data, CALIBRATION_FOLDERS)
    )


def pipeline_crops(images: Sequence[NamedImage], config: Any = None) -> list[np.ndarray]:
    """The naming stage's crops of every depth object of the images that have depth.

    ``config``: a PipelineConfig (default: the defaults) giving the depth and naming
    settings. Returns (h, w, 3) uint8 RGB crops.
    """
    from fallguard.depth.obstacles import detect_obstacles
    from fallguard.naming.name import pipeline_crop
    from fallguard.pipeline.config import PipelineConfig

    cfg = config or PipelineConfig()
    crops = []
    for image in images:
        if image.frame is None or image.frame.depth_m is None:
            continue
        _, objects = detect_obstacles(image.frame, cfg.depth)
        crops += [pipeline_crop(image.rgb, obj, cfg.naming)[1] for obj in objects]
    return crops


def box_matches(reference: Sequence[Any], test: Sequence[Any], min_iou: float = MATCH_IOU) -> int:
    """Count of one-to-one matches between two lists of Detection2D: same class and IoU >=
    `min_iou`, pairs taken greedily by decreasing IoU."""
    from fallguard.boxes import box_iou

    pairs = []
    for i, r in enumerate(reference):
        for j, t in enumerate(test):
            if r.class_id == t.class_id:
                iou = box_iou(r.box_px, t.box_px)
                if iou >= min_iou:
                    pairs.append((iou, i, j))
    used_r, used_t, n = set(), set(), 0
    for _, i, j in sorted(pairs, reverse=True):
        if i not in used_r and j not in used_t:
            used_r.add(i)
            used_t.add(j)
            n += 1
    return n


@dataclass
class DetectorAgreement:
    """Boxes of the float32 and the tested (INT8 or bfloat16) detector over a set, and their
    one-to-one matches."""

    images: int
    float32_boxes: int
    test_boxes: int
    matched: int
    worst_image: str
    worst_image_f1: float

    @property
    def f1(self) -> float:
        total = self.float32_boxes + self.test_boxes
        return 1.0 if total == 0 else 2.0 * self.matched / total


@dataclass
class ClassifierAgreement:
    """Top-1 labels (and the naming vote's category) of float32 and the tested precision on
    the same crops."""

    crops: int
    top1_agree: int
    category_agree: int

    @property
    def top1(self) -> float:
        return 1.0 if self.crops == 0 else self.top1_agree / self.crops

    @property
    def category(self) -> float:
        return 1.0 if self.crops == 0 else self.category_agree / self.crops


def detector_agreement(
    reference: Any, test: Any, images: Sequence[NamedImage]
) -> DetectorAgreement:
    """DetectorAgreement of detector `test` against `reference` on `images`."""
    n_ref = n_test = n_match = 0
    worst, worst_f1 = "", 1.0
    for image in images:
        a, b = reference.detect(image.rgb), test.detect(image.rgb)
        m = box_matches(a, b)
        n_ref, n_test, n_match = n_ref + len(a), n_test + len(b), n_match + m
        f1 = 1.0 if not a and not b else 2.0 * m / (len(a) + len(b))
        if f1 < worst_f1:
            worst, worst_f1 = image.name, f1
    return DetectorAgreement(len(images), n_ref, n_test, n_match, worst, worst_f1)


def classifier_agreement(
    reference: Any, test: Any, crops: Sequence[np.ndarray], config: Any = None
) -> ClassifierAgreement:
    """ClassifierAgreement of classifier `test` against `reference` on `crops`; the category
    is the naming vote (``fallguard.naming.name.choose_name``) of the top-k of ``config``
    (a NamingConfig, default the defaults)."""
    from fallguard.naming.config import NamingConfig
    from fallguard.naming.name import choose_name

    cfg = config or NamingConfig()
    top1 = cat = 0
    batch = cfg.max_objects
    for k in range(0, len(crops), batch):
        part = crops[k : k + batch]
        for a, b in zip(
            reference.classify_batch(part, cfg.top_k),
            test.classify_batch(part, cfg.top_k),
            strict=True,
        ):
            top1 += a[0].class_id == b[0].class_id
            cat += choose_name(a)[1] == choose_name(b)[1]
    return ClassifierAgreement(len(crops), top1, cat)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--precision",
        choices=REDUCED_PRECISIONS,
        action="append",
        help="the precision checked (repeat for more; default: each that can run here)",
    )
    parser.add_argument("--detector-int8", type=Path, help="INT8 NanoDet (default: bundled)")
    parser.add_argument("--classifier-int8", type=Path, help="INT8 classifier (default: bundled)")
    parser.add_argument("--data", type=Path, help="shared data folder (default ../shared/data)")
    parser.add_argument("--json", type=Path, metavar="OUT", help="also write the figures here")


def runnable_precisions() -> list[str]:
    """The reduced precisions this machine can check: int8 when both bundled INT8 files are
    present, bfloat16 and mixed when OpenVINO reports native bfloat16 on this CPU."""
    from fallguard.models.classifier import CLASSIFIER_FILES, DEFAULT_CLASSIFIER
    from fallguard.models.nanodet import NANODET_FILE
    from fallguard.models.paths import runnable_precisions as runnable

    detector = runnable(NANODET_FILE)
    classifier = runnable(CLASSIFIER_FILES[DEFAULT_CLASSIFIER], classifier=True)
    # mixed is the classifier's alone; its check runs the bfloat16 detector beside it.
    return [p for p in REDUCED_PRECISIONS if p in classifier and (p in detector or p == "mixed")]


def evaluate(
    precision: str = "int8",
    detector_file: Path | None = None,
    classifier_file: Path | None = None,
    data: Path | None = None,
) -> dict[str, Any]:
    """Both agreements (module doc) of `precision` against float32 and whether each passes,
    as a JSON-able dict. ``detector_file`` / ``classifier_file``: the files run in
    `precision` (default: the bundled ones; for bfloat16 and mixed, the float32 files;
    mixed is the classifier's, its detector runs bfloat16)."""
    from fallguard.models.classifier import Classifier
    from fallguard.models.detector import load_detector
    from fallguard.pipeline.config import PipelineConfig

    if precision not in REDUCED_PRECISIONS:
        raise InputError("precision", f"choose from {REDUCED_PRECISIONS}, not {precision!r}")
    cfg = PipelineConfig()
    images = agreement_images(data)
    crops = pipeline_crops(images, cfg)
    threshold = cfg.detector_score_threshold
    det32 = load_detector("nanodet", precision="float32", score_threshold=threshold)
    # mixed is the classifier's precision; its detector is the bfloat16 one.
    det_precision = "bfloat16" if precision == "mixed" else precision
    det_test = load_detector(
        "nanodet", detector_file, precision=det_precision, score_threshold=threshold
    )
    det = detector_agreement(det32, det_test, images)
    clf32 = Classifier(precision="float32")
    clf_test = Classifier(classifier_file, precision=precision)
    clf = classifier_agreement(clf32, clf_test, crops, cfg.naming)
    return {
        "precision": precision,
        "detector": {
            **asdict(det),
            "f1": round(det.f1, 4),
            "min_f1": DETECTOR_MIN_F1,
            "passes": det.f1 >= DETECTOR_MIN_F1,
        },
        "classifier": {
            **asdict(clf),
            "top1": round(clf.top1, 4),
            "category": round(clf.category, 4),
            "min_top1": CLASSIFIER_MIN_TOP1,
            "passes": clf.top1 >= CLASSIFIER_MIN_TOP1,
        },
    }


def format_figures(figures: dict[str, Any]) -> str:
    """The figures of `evaluate` as a few lines."""
    d, c = figures["detector"], figures["classifier"]
    name = figures["precision"] if figures["precision"] != "int8" else "INT8"
    return "\n".join(
        [
            f"detector   {name} vs float32 on {d['images']} images: F1 {d['f1']:.3f} "
            f"({d['matched']} matched of {d['float32_boxes']} float32 / {d['test_boxes']} "
            f"{name} boxes; worst {d['worst_image']!r} {d['worst_image_f1']:.2f}) "
            f"{'passes' if d['passes'] else 'FAILS'} (>= {d['min_f1']})",
            f"classifier {name} vs float32 on {c['crops']} pipeline crops: top-1 "
            f"{c['top1']:.3f}, category {c['category']:.3f} "
            f"{'passes' if c['passes'] else 'FAILS'} (>= {c['min_top1']})",
        ]
    )


def run(args: argparse.Namespace) -> int:
    precisions = args.precision or runnable_precisions()
    if not precisions:
        print(
            "error: no reduced precision runs here (no bundled INT8 files, no native "
            "bfloat16 on this CPU)"
        )
        return 2
    results = []
    try:
        for precision in precisions:
            int8 = precision == "int8"
            figures = evaluate(
                precision,
                args.detector_int8 if int8 else None,
                args.classifier_int8 if int8 else None,
                args.data,
            )
            print(format_figures(figures))
            results.append(figures)
    except InputError as exc:
        print(f"error: {exc}")
        return 2
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    return 0 if all(f["detector"]["passes"] and f["classifier"]["passes"] for f in results) else 1
