"""yolo-onnx backend on small ONNX graphs built here with known outputs.

No Ultralytics weights can be downloaded, so the graphs stand in for an export: same input
([1, 3, S, S] RGB 0..1) and output layouts, with box values chosen so the decoded pixel boxes
are known exactly. One graph also reads input pixels into its scores, which checks the
letterbox padding value and the RGB 0..1 scaling.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from fallguard.errors import InputError
from fallguard.models.detector import load_detector
from fallguard.models.yolo_onnx import parse_yolo_output

N_CLS = 80
SIDE = 320  # export input size
# A 640x480 frame letterboxed to 320x320: scale 0.5, 40 px grey above and below.
SCALE, PAD_Y = 0.5, 40.0


def save(model_nodes, inputs, outputs, inits, path: Path) -> Path:
    graph = helper.make_graph(model_nodes, "yolo_stub", inputs, outputs, initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, path)
    return path


def image_input(dims=(1, 3, SIDE, SIDE)):
    return helper.make_tensor_value_info("images", TensorProto.FLOAT, list(dims))


def constant_output_model(path: Path, value: np.ndarray, dims=(1, 3, SIDE, SIDE)) -> Path:
    """output0 = value + 0 * mean(images): a fixed output that still consumes the input."""
    c = numpy_helper.from_array(value.astype(np.float32), "value")
    zero = numpy_helper.from_array(np.zeros((), np.float32), "zero")
    nodes = [
        helper.make_node("ReduceMean", ["images"], ["m"], keepdims=0),
        helper.make_node("Mul", ["m", "zero"], ["z"]),
        helper.make_node("Add", ["value", "z"], ["output0"]),
    ]
    out = helper.make_tensor_value_info("output0", TensorProto.FLOAT, list(value.shape))
    return save(nodes, [image_input(dims)], [out], [c, zero], path)


def net_box(x0: float, y0: float, x1: float, y1: float) -> list[float]:
    """Source-pixel box -> (cx, cy, w, h) in the letterboxed 320x320 input."""
    a, b, c, d = x0 * SCALE, y0 * SCALE + PAD_Y, x1 * SCALE, y1 * SCALE + PAD_Y
    return [(a + c) / 2, (b + d) / 2, c - a, d - b]


FRAME = np.zeros((480, 640, 3), np.uint8)
CAT_BOX = (100.0, 60.0, 300.0, 260.0)
CUP_BOX = (400.0, 300.0, 480.0, 400.0)


def test_yolov8_layout_decodes_to_known_pixel_boxes(tmp_path: Path) -> None:
    out = np.zeros((1, 4 + N_CLS, 3), np.float32)  # [1, 84, N]
    out[0, :4, 0], out[0, 4 + 15, 0] = net_box(*CAT_BOX), 0.9  # cat
    out[0, :4, 1], out[0, 4 + 41, 1] = net_box(*CUP_BOX), 0.7  # cup
    # Same class, heavy overlap with the cat, lower score: removed by NMS.
    out[0, :4, 2], out[0, 4 + 15, 2] = net_box(105, 60, 300, 265), 0.6
    det = load_detector("yolo-onnx", constant_output_model(tmp_path / "v8.onnx", out))
    dets = det.detect(FRAME)
    assert [(d.class_name, round(d.score, 3)) for d in dets] == [("cat", 0.9), ("cup", 0.7)]
    np.testing.assert_allclose(dets[0].box_px, CAT_BOX, atol=1e-3)
    np.testing.assert_allclose(dets[1].box_px, CUP_BOX, atol=1e-3)


def test_yolov5_layout_multiplies_objectness(tmp_path: Path) -> None:
    out = np.zeros((1, 2, 5 + N_CLS), np.float32)  # [1, N, 85]
    out[0, 0, :4], out[0, 0, 4], out[0, 0, 5 + 16] = net_box(*CAT_BOX), 0.8, 0.9  # dog
    out[0, 1, :4], out[0, 1, 4], out[0, 1, 5 + 0] = net_box(*CUP_BOX), 0.5, 0.6  # 0.3 person
    det = load_detector("yolo-onnx", constant_output_model(tmp_path / "v5.onnx", out))
    dets = det.detect(FRAME)
    assert [d.class_name for d in dets] == ["dog"]
    assert dets[0].score == pytest.approx(0.72)
    np.testing.assert_allclose(dets[0].box_px, CAT_BOX, atol=1e-3)
    low = load_detector("yolo-onnx", tmp_path / "v5.onnx", score_threshold=0.25).detect(FRAME)
    assert [(d.class_name, round(d.score, 3)) for d in low] == [("dog", 0.72), ("person", 0.3)]


def test_letterbox_padding_and_scaling_reach_the_network(tmp_path: Path) -> None:
    """Class 0 score = input pixel (0, 0) (padding), class 1 score = a pixel of the image."""
    inits = [
        numpy_helper.from_array(np.array(net_box(*CAT_BOX), np.float32).reshape(1, 4, 1), "b0"),
        numpy_helper.from_array(np.array(net_box(*CUP_BOX), np.float32).reshape(1, 4, 1), "b1"),
        numpy_helper.from_array(np.zeros((1, 1, 1), np.float32), "z11"),
        numpy_helper.from_array(np.zeros((1, N_CLS - 2, 2), np.float32), "rest"),
        numpy_helper.from_array(np.array([0, 0, 0, 0], np.int64), "s_pad"),
        numpy_helper.from_array(np.array([1, 1, 1, 1], np.int64), "e_pad"),
        numpy_helper.from_array(np.array([0, 0, 160, 160], np.int64), "s_img"),
        numpy_helper.from_array(np.array([1, 1, 161, 161], np.int64), "e_img"),
        numpy_helper.from_array(np.array([1, 1, 1], np.int64), "shape111"),
    ]
    nodes = [
        helper.make_node("Slice", ["images", "s_pad", "e_pad"], ["pad4"]),
        helper.make_node("Reshape", ["pad4", "shape111"], ["pad"]),
        helper.make_node("Slice", ["images", "s_img", "e_img"], ["img4"]),
        helper.make_node("Reshape", ["img4", "shape111"], ["img"]),
        helper.make_node("Concat", ["b0", "b1"], ["boxes"], axis=2),
        helper.make_node("Concat", ["pad", "z11"], ["row0"], axis=2),
        helper.make_node("Concat", ["z11", "img"], ["row1"], axis=2),
        helper.make_node("Concat", ["row0", "row1", "rest"], ["cls"], axis=1),
        helper.make_node("Concat", ["boxes", "cls"], ["output0"], axis=1),
    ]
    out = helper.make_tensor_value_info("output0", TensorProto.FLOAT, [1, 4 + N_CLS, 2])
    path = save(nodes, [image_input()], [out], inits, tmp_path / "probe.onnx")
    frame = np.full((480, 640, 3), 200, np.uint8)
    frame[..., 1:] = 0  # red: the first (R) channel is read
    dets = load_detector("yolo-onnx", path, score_threshold=0.1).detect(frame)
    scores = {d.class_name: d.score for d in dets}
    assert scores["person"] == pytest.approx(114 / 255, abs=1e-6)  # grey 114 padding
    assert scores["bicycle"] == pytest.approx(200 / 255, abs=1e-6)  # image pixel, R channel


def test_dynamic_input_uses_configured_size(tmp_path: Path) -> None:
    out = np.zeros((1, 4 + N_CLS, 1), np.float32)
    out[0, :4, 0], out[0, 4 + 15, 0] = net_box(*CAT_BOX), 0.9
    path = constant_output_model(tmp_path / "dyn.onnx", out, dims=("n", 3, "h", "w"))
    det = load_detector("yolo-onnx", path, input_size_px=SIDE)
    assert det.input_hw == (SIDE, SIDE)
    np.testing.assert_allclose(det.detect(FRAME)[0].box_px, CAT_BOX, atol=1e-3)
    with pytest.raises(InputError, match="fixed at 320x320"):
        load_detector(
            "yolo-onnx", constant_output_model(tmp_path / "f.onnx", out), input_size_px=640
        )


def test_unknown_output_layout() -> None:
    with pytest.raises(InputError, match="fits neither"):
        parse_yolo_output(np.zeros((1, 100, 7), np.float32), N_CLS)
