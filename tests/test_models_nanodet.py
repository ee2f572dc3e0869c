"""NanoDet (bundled ONNX) on real photos that ship in packages."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from fallguard.errors import InputError
from fallguard.models.detector import Detector, DetectorConfig, load_detector
from fallguard.models.nanodet import NanoDetDetector, decode_level, preprocess_nanodet
from fallguard.models.sample_images import chelsea_frame, coffee_frame
from fallguard.models.types import Detection2D

DOG_JPG = Path("/usr/share/darknet/data/dog.jpg")


@pytest.fixture(scope="module")
def nanodet() -> NanoDetDetector:
    return load_detector("nanodet")


def best(dets: list[Detection2D], name: str) -> Detection2D:
    hits = [d for d in dets if d.class_name == name]
    assert hits, f"no {name!r} among {[(d.class_name, round(d.score, 2)) for d in dets]}"
    return max(hits, key=lambda d: d.score)


def iou(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    area = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / area


def test_is_a_detector(nanodet: NanoDetDetector) -> None:
    assert isinstance(nanodet, Detector)
    assert len(nanodet.class_names) == 80 and nanodet.class_names[15] == "cat"


def test_chelsea_is_a_cat_around_the_photo(nanodet: NanoDetDetector) -> None:
    framed = chelsea_frame()
    cat = best(nanodet.detect(framed.rgb), "cat")
    assert cat.score > 0.4
    assert cat.class_id == 15
    # The cat fills most of the pasted photo (320x213 px centred in 640x480).
    assert iou(cat.box_px, framed.photo_box_px) > 0.6
    cx, cy = 0.5 * (cat.box_px[0] + cat.box_px[2]), 0.5 * (cat.box_px[1] + cat.box_px[3])
    assert 250 < cx < 390 and 180 < cy < 300


def test_coffee_is_a_cup(nanodet: NanoDetDetector) -> None:
    framed = coffee_frame()
    cup = best(nanodet.detect(framed.rgb), "cup")
    assert cup.score > 0.4
    x0, y0, x1, y1 = cup.box_px
    px0, py0, px1, py1 = framed.photo_box_px
    # The cup stands in the middle third of the photo, inside it.
    assert px0 <= x0 < x1 <= px1 and py0 <= y0 < y1 <= py1
    assert px0 + 0.2 * (px1 - px0) < 0.5 * (x0 + x1) < px0 + 0.8 * (px1 - px0)


@pytest.mark.skipif(not DOG_JPG.exists(), reason=f"{DOG_JPG} absent (apt-get install darknet)")
def test_darknet_dog_photo(nanodet: NanoDetDetector) -> None:
    rgb = cv2.imread(str(DOG_JPG))[:, :, ::-1].copy()
    h, w = rgb.shape[:2]
    dets = nanodet.detect(rgb)
    dog, bike = best(dets, "dog"), best(dets, "bicycle")
    assert dog.score > 0.4 and bike.score > 0.4
    # dog.jpg (768x576): the dog sits bottom-left, the bicycle spans the middle.
    assert dog.box_px[0] < 0.3 * w and dog.box_px[3] > 0.8 * h
    assert 0.5 * (dog.box_px[0] + dog.box_px[2]) < 0.5 * w
    assert bike.box_px[2] - bike.box_px[0] > 0.4 * w
    for d in dets:
        x0, y0, x1, y1 = d.box_px
        assert 0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h


def test_threshold_and_max_detections(nanodet: NanoDetDetector) -> None:
    rgb = chelsea_frame().rgb
    loose = NanoDetDetector(config=DetectorConfig(score_threshold=0.05))
    many = loose.detect(rgb)
    assert len(many) > len(nanodet.detect(rgb))
    assert all(d.score >= 0.05 for d in many)
    assert [d.score for d in many] == sorted((d.score for d in many), reverse=True)
    capped = NanoDetDetector(config=DetectorConfig(score_threshold=0.05, max_detections=2))
    assert len(capped.detect(rgb)) == 2


def test_blank_frame_has_no_confident_objects(nanodet: NanoDetDetector) -> None:
    assert nanodet.detect(np.full((480, 640, 3), 128, np.uint8)) == []


def test_preprocess_is_bgr_normalized() -> None:
    rgb = np.zeros((8, 8, 3), np.uint8)
    rgb[..., 0] = 255  # pure red
    blob, mapping = preprocess_nanodet(rgb, (416, 416), letterbox_input=False)
    assert blob.shape == (1, 3, 416, 416) and blob.dtype == np.float32
    # Channel 2 is red in BGR order.
    assert blob[0, 2, 200, 200] == pytest.approx((255 - 123.675) / 58.395, rel=1e-5)
    assert blob[0, 0, 200, 200] == pytest.approx((0 - 103.53) / 57.375, rel=1e-5)
    assert mapping.scale_x == pytest.approx(52.0)


def test_decode_level_known_distribution() -> None:
    cfg = DetectorConfig(score_threshold=0.5)
    cls = np.zeros((4, 80), np.float32)  # a 2x2 grid
    cls[3, 15] = 0.9  # cell (x=1, y=1)
    reg = np.full((4, 44), -50.0, np.float32)
    for side, bin_ in enumerate((2, 1, 3, 4)):  # all mass on one bin per side
        reg[3, side * 11 + bin_] = 50.0
    boxes, scores, ids = decode_level(cls, reg, 32.0, 2, cfg)
    centre = 1.5 * 32.0
    np.testing.assert_allclose(
        boxes[0], [centre - 64, centre - 32, centre + 96, centre + 128], atol=1e-3
    )
    assert ids.tolist() == [15] and scores[0] == pytest.approx(0.9)


def test_bad_input(nanodet: NanoDetDetector) -> None:
    with pytest.raises(InputError, match="HxWx3"):
        nanodet.detect(np.zeros((480, 640), np.uint8))
    with pytest.raises(InputError, match="uint8"):
        nanodet.detect(np.zeros((480, 640, 3), np.float32))
