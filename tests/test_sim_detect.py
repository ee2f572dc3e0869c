"""A real COCO detector (the bundled NanoDet) on the simulated paper scene.

The paper scene is built so that, as in the paper, a color detector sees both cats and
the book, and has no COCO class for the power adapter. Skips when the model is absent.
"""

from __future__ import annotations

import pytest

from fallguard.models.paths import models_dir
from fallguard.sim import NoiseModel, paper_scene, render

MODEL = models_dir() / "nanodet.onnx"


def _iou(a, b) -> float:
    x0, y0 = max(a[0], b[0]), max(a[1], b[1])
    x1, y1 = min(a[2], b[2]), min(a[3], b[3])
    inter = max(0.0, x1 - x0) * max(0.0, y1 - y0)
    area = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / area


@pytest.fixture(scope="module")
def detector():
    if not MODEL.is_file():
        pytest.skip(f"{MODEL} is absent")
    from fallguard.models.detector import load_detector

    return load_detector("nanodet")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_nanodet_sees_the_cats_and_the_book_but_not_the_adapter(detector, seed):
    frame, truth = render(paper_scene(), noise=NoiseModel(), seed=seed)
    detections = detector.detect(frame.color)
    for inst in truth.by_name("cat") + truth.by_name("book"):
        matches = [d for d in detections if _iou(d.box_px, inst.bbox_px) >= 0.5]
        assert any(d.class_name == inst.name for d in matches), (inst.name, matches)
    for inst in truth.by_name("power adapter") + truth.by_name("power cord"):
        assert not [d for d in detections if _iou(d.box_px, inst.bbox_px) >= 0.3], inst.name
