"""darknet backend: Debian's real yolov3 cfgs through OpenCV DNN with generated weights.

The weights are generated (none can be downloaded), so detections are meaningless; what is
checked is the real thing around them: the weights size the cfg implies, loading, a
608x608 forward pass, and that decoding maps the network's rows to source pixels.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from fallguard.errors import InputError
from fallguard.models.darknet import DarknetDetector
from fallguard.models.darknet_cfg import (
    HEADER_BYTES,
    parse_cfg,
    weights_float_count,
    write_generated_weights,
)
from fallguard.models.detector import DetectorConfig, load_detector
from fallguard.models.labels import read_names

DARKNET = Path("/usr/share/darknet")
CFG_DIR, DATA_DIR = DARKNET / "cfg", DARKNET / "data"
pytestmark = pytest.mark.skipif(
    not (CFG_DIR / "yolov3-spp.cfg").exists(),
    reason="Debian package darknet absent (tools/install_system_deps.sh installs it as root)",
)


@pytest.fixture(scope="module")
def weights_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("darknet")


@pytest.fixture(scope="module")
def spp(weights_dir: Path) -> DarknetDetector:
    cfg = CFG_DIR / "yolov3-spp.cfg"
    weights = write_generated_weights(cfg, weights_dir / "yolov3-spp.weights", seed=1)
    return load_detector(
        "darknet", cfg, weights=weights, class_names=DATA_DIR / "coco.names", score_threshold=0.0
    )


@pytest.fixture(scope="module")
def dog_rgb() -> np.ndarray:
    return cv2.imread(str(DATA_DIR / "dog.jpg"))[:, :, ::-1].copy()


def test_weights_sizes_match_the_published_files() -> None:
    # Byte sizes of the original yolov3.weights and yolov3-tiny.weights releases.
    for name, size in (("yolov3", 248_007_048), ("yolov3-tiny", 35_434_956)):
        assert HEADER_BYTES + 4 * weights_float_count(parse_cfg(CFG_DIR / f"{name}.cfg")) == size


def test_generated_file_has_header_and_exact_size(weights_dir: Path) -> None:
    cfg = CFG_DIR / "yolov3-tiny.cfg"
    path = write_generated_weights(cfg, weights_dir / "tiny.weights")
    n = weights_float_count(parse_cfg(cfg))
    assert path.stat().st_size == HEADER_BYTES + 4 * n
    header = np.fromfile(path, "<i4", 3)
    assert header.tolist() == [0, 2, 0]
    body = np.fromfile(path, "<f4", offset=HEADER_BYTES)
    assert np.isfinite(body).all() and body.std() > 0


def test_yolov3_spp_runs_at_608_and_decodes(spp: DarknetDetector, dog_rgb: np.ndarray) -> None:
    assert spp.input_hw == (608, 608)
    assert spp.class_names == tuple(read_names(DATA_DIR / "coco.names"))
    outs, mapping = spp.forward(dog_rgb)
    # Three YOLO scales at 608: 19, 38, 76 cells a side, 3 anchors, 85 values a row.
    assert sorted(o.shape for o in outs) == [(1083, 85), (4332, 85), (17328, 85)]
    rows = np.concatenate(outs)
    dets = spp.detect(dog_rgb)
    assert 0 < len(dets) <= spp.config.max_detections
    h, w = dog_rgb.shape[:2]
    for d in dets:
        x0, y0, x1, y1 = d.box_px
        assert 0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h
        assert 0 <= d.class_id < 80 and d.class_name == spp.class_names[d.class_id]
    # The best detection is the row/class with the highest score, mapped back by hand.
    cls_scores = rows[:, 5:]
    r, c = np.unravel_index(np.argmax(cls_scores), cls_scores.shape)
    assert dets[0].class_id == c and dets[0].score == pytest.approx(float(cls_scores[r, c]))
    cx, cy, bw, bh = rows[r, :4] * 608
    scale = 608 / 768  # dog.jpg is 768x576: letterboxed 608x456, 76 px grey above
    assert mapping.offset_y_px == 76 and mapping.scale_x == pytest.approx(scale)
    expect = np.clip(
        [(cx - bw / 2) / scale, (cy - bh / 2 - 76) / scale, (cx + bw / 2) / scale,
         (cy + bh / 2 - 76) / scale],
        0, [w, h, w, h],
    )  # fmt: skip
    np.testing.assert_allclose(dets[0].box_px, expect, rtol=1e-4, atol=1e-3)


def test_threshold_filters(spp: DarknetDetector, dog_rgb: np.ndarray) -> None:
    strict = DarknetDetector(
        spp.cfg_path, spp.weights_path, DetectorConfig(score_threshold=0.99, input_size_px=320)
    )
    assert strict.input_hw == (320, 320)
    assert all(d.score >= 0.99 for d in strict.detect(dog_rgb))


def test_truncated_weights_are_refused(weights_dir: Path) -> None:
    cfg = CFG_DIR / "yolov3-tiny.cfg"
    bad = weights_dir / "short.weights"
    bad.write_bytes(b"\0" * 1000)
    with pytest.raises(InputError, match="needs 35434956"):
        load_detector("darknet", cfg, weights=bad)


def test_cfg_parse_errors(tmp_path: Path) -> None:
    p = tmp_path / "x.cfg"
    p.write_text("[convolutional]\nfilters=3\n")
    with pytest.raises(InputError, match=r"must start with a \[net\]"):
        parse_cfg(p)
    p.write_text("[net]\nwidth=416\n[convolutional\n")
    with pytest.raises(InputError, match=r"x\.cfg:3"):
        parse_cfg(p)
