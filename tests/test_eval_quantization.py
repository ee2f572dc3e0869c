"""INT8 agreement figures: box matching, F1, classifier agreement; bundled precisions."""

from __future__ import annotations

import numpy as np
import pytest

from fallguard.errors import InputError
from fallguard.eval.quantization import (
    NamedImage,
    box_matches,
    classifier_agreement,
    detector_agreement,
)
from fallguard.models.paths import precision_file
from fallguard.models.types import Classification, Detection2D


def _det(box, class_id=0, score=0.9) -> Detection2D:
    return Detection2D(tuple(float(v) for v in box), class_id, f"c{class_id}", score)


@pytest.mark.parametrize(
    ("reference", "test", "matched"),
    [
        ([_det((0, 0, 10, 10))], [_det((0, 0, 10, 10))], 1),
        ([_det((0, 0, 10, 10))], [_det((0, 0, 10, 10), class_id=1)], 0),  # other class
        ([_det((0, 0, 10, 10))], [_det((5, 0, 15, 10))], 0),  # IoU 1/3
        ([_det((0, 0, 10, 10))], [_det((2, 0, 12, 10))], 1),  # IoU 8/12
        # One to one: two test boxes on one reference box match once.
        ([_det((0, 0, 10, 10))], [_det((0, 0, 10, 10)), _det((1, 0, 10, 10))], 1),
        ([], [_det((0, 0, 10, 10))], 0),
    ],
)
def test_box_matches_same_class_iou_one_to_one(reference, test, matched) -> None:
    assert box_matches(reference, test) == matched


class _Boxes:
    def __init__(self, per_image):
        self.per_image = iter(per_image)

    def detect(self, rgb):
        return next(self.per_image)


def test_detector_agreement_f1_and_worst_image() -> None:
    images = [NamedImage(f"im{i}", np.zeros((4, 4, 3), np.uint8)) for i in range(3)]
    box = _det((0, 0, 10, 10))
    ref = _Boxes([[box, _det((20, 20, 30, 30))], [box], []])
    test = _Boxes([[box], [box], []])
    agreement = detector_agreement(ref, test, images)
    assert (agreement.float32_boxes, agreement.test_boxes, agreement.matched) == (3, 2, 2)
    assert agreement.f1 == pytest.approx(0.8)
    assert (agreement.worst_image, agreement.worst_image_f1) == ("im0", pytest.approx(2 / 3))


CAT = Classification("tabby", "n02123045", 0.6, 281)
TIGER = Classification("tiger cat", "n02123159", 0.3, 282)
SHOE = Classification("running shoe", "n04120489", 0.7, 770)


class _Labels:
    def __init__(self, top):
        self.top = top

    def classify_batch(self, crops, top_k=5):
        return [self.top for _ in crops]


@pytest.mark.parametrize(
    ("test_top", "top1", "category"),
    [([CAT, TIGER], 1.0, 1.0), ([TIGER, CAT], 0.0, 1.0), ([SHOE], 0.0, 0.0)],
)
def test_classifier_agreement_top1_and_category(test_top, top1, category) -> None:
    crops = [np.zeros((8, 8, 3), np.uint8)] * 7
    agreement = classifier_agreement(_Labels([CAT, TIGER]), _Labels(test_top), crops)
    assert agreement.crops == 7
    assert (agreement.top1, agreement.category) == (top1, category)


@pytest.mark.parametrize(
    ("precision", "name"),
    [("float32", "nanodet.onnx"), ("int8", "nanodet.int8.onnx")],
)
def test_precision_file_names(precision: str, name: str) -> None:
    assert precision_file("nanodet.onnx", precision) == name


def test_unknown_precision_and_missing_int8_file_are_one_line_errors(tmp_path, monkeypatch) -> None:
    from fallguard.models.classifier import Classifier

    with pytest.raises(InputError, match="unknown precision 'int4'"):
        precision_file("nanodet.onnx", "int4")
    monkeypatch.setenv("FALLGUARD_MODELS_DIR", str(tmp_path))
    missing = r"efficientnet_lite0\.int8\.onnx.*bundled model is missing"
    with pytest.raises(InputError, match=missing):
        Classifier(precision="int8")
