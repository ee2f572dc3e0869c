"""Detector factory, configuration, NMS, box mapping and bundled-model lookup."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fallguard.boxes import nms_per_class
from fallguard.errors import InputError
from fallguard.models._image import letterbox, resize_plain
from fallguard.models.detector import DetectorConfig, load_detector
from fallguard.models.labels import coco_names, imagenet_classes
from fallguard.models.paths import MODELS_DIR_ENV, bundled_model, models_dir


def test_unknown_detector_and_option() -> None:
    with pytest.raises(InputError, match="unknown detector 'ssd'"):
        load_detector("ssd")
    with pytest.raises(InputError, match="unknown option"):
        load_detector("nanodet", score_treshold=0.3)
    with pytest.raises(InputError, match="needs a model path"):
        load_detector("yolo-onnx")


def test_missing_model_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist") as exc:
        load_detector("yolo-onnx", tmp_path / "nope.onnx")
    assert "nope.onnx" in str(exc.value)
    with pytest.raises(InputError, match="darknet cfg file does not exist"):
        load_detector("darknet", tmp_path / "yolov3.cfg")


def test_not_an_onnx_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(InputError, match="not a loadable ONNX model"):
        load_detector("nanodet", bad)


def test_models_dir_env_override(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    assert (models_dir() / "nanodet.onnx").is_file()
    monkeypatch.setenv(MODELS_DIR_ENV, str(tmp_path))
    assert models_dir() == tmp_path
    with pytest.raises(InputError, match="bundled model is missing") as exc:
        bundled_model("nanodet.onnx")
    assert str(tmp_path) in str(exc.value)
    with pytest.raises(InputError, match=MODELS_DIR_ENV):
        load_detector("nanodet")


def test_config_validation() -> None:
    with pytest.raises(InputError, match="score_threshold"):
        DetectorConfig(score_threshold=1.5)
    with pytest.raises(InputError, match="nms_iou"):
        DetectorConfig(nms_iou=0.0)
    with pytest.raises(InputError, match="multiple of 32"):
        DetectorConfig(input_size_px=500)
    det = load_detector("nanodet", score_threshold=0.6, nms_iou=0.4, max_detections=7)
    assert (det.config.score_threshold, det.config.nms_iou, det.config.max_detections) == (
        0.6,
        0.4,
        7,
    )


def test_nms_is_per_class() -> None:
    boxes = np.array(
        [[0, 0, 10, 10], [1, 1, 11, 11], [0, 0, 10, 10], [50, 50, 60, 60]], dtype=float
    )
    scores = np.array([0.9, 0.8, 0.7, 0.6])
    classes = np.array([0, 0, 1, 0])
    keep = nms_per_class(boxes, scores, classes, iou_threshold=0.5)
    # Box 1 overlaps box 0 (IoU 0.68) in the same class; box 2 is another class.
    assert keep.tolist() == [0, 2, 3]
    assert nms_per_class(boxes, scores, classes, iou_threshold=0.7).tolist() == [0, 1, 2, 3]
    assert nms_per_class(np.zeros((0, 4)), np.zeros(0), np.zeros(0, int), 0.5).size == 0


def test_letterbox_and_plain_mappings_invert() -> None:
    img = np.zeros((480, 640, 3), np.uint8)
    out, m = letterbox(img, (416, 416), (114, 114, 114))
    assert out.shape == (416, 416, 3)
    assert m.scale_x == m.scale_y == pytest.approx(0.65) and m.offset_y_px == 52.0
    assert (out[:52] == 114).all() and (out[-52:] == 114).all() and (out[52:364] == 0).all()
    src = np.array([[100.0, 50.0, 300.0, 400.0]])
    net = src * 0.65 + [0, 52, 0, 52]
    np.testing.assert_allclose(m.to_source(net), src)
    _, p = resize_plain(img, (416, 416))
    np.testing.assert_allclose(p.to_source(src * [0.65, 416 / 480, 0.65, 416 / 480]), src)
    # Boxes past the border are clipped to the source image.
    np.testing.assert_allclose(m.to_source(np.array([[-10, 0, 500, 500]])), [[0, 0, 640, 480]])


@pytest.mark.parametrize(
    ("shape_hw", "size_hw"),
    [
        ((480, 640), (416, 416)),
        ((720, 1280), (608, 608)),
        ((501, 333), (416, 416)),
        ((7, 9), (32, 64)),
    ],
)
def test_letterbox_is_the_resized_image_pasted_on_the_pad_colour(
    shape_hw: tuple[int, int], size_hw: tuple[int, int]
) -> None:
    import cv2

    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (*shape_hw, 3), dtype=np.uint8)
    pad = (124, 116, 104)
    out, m = letterbox(img, size_hw, pad)
    new_w, new_h = round(shape_hw[1] * m.scale_x), round(shape_hw[0] * m.scale_y)
    x0, y0 = int(m.offset_x_px), int(m.offset_y_px)
    expected = np.empty((*size_hw, 3), np.uint8)
    expected[...] = pad
    expected[y0 : y0 + new_h, x0 : x0 + new_w] = cv2.resize(
        img, (new_w, new_h), interpolation=cv2.INTER_LINEAR
    )
    assert out.dtype == np.uint8 and out.flags.c_contiguous
    np.testing.assert_array_equal(out, expected)
    # The image is centred: the two pads of an axis differ by at most one pixel.
    assert abs((size_hw[0] - new_h - y0) - y0) <= 1 and abs((size_hw[1] - new_w - x0) - x0) <= 1


def test_label_files() -> None:
    names = coco_names()
    assert len(names) == 80 and names[0] == "person" and names[79] == "toothbrush"
    classes = imagenet_classes()
    assert len(classes) == 1000
    assert classes[281].wordnet_id == "n02123045" and classes[281].name == "tabby"
    assert [c.wordnet_id for c in classes] == sorted(c.wordnet_id for c in classes)
