"""bfloat16 inference on OpenVINO: the session adapter, the "auto" precision, agreement."""

from __future__ import annotations

import numpy as np
import pytest

from fallguard.errors import InputError
from fallguard.models import _openvino
from fallguard.models._onnx import make_session
from fallguard.models.paths import bundled_model, precision_file, resolve_precision

needs_openvino = pytest.mark.skipif(
    not _openvino.openvino_available(), reason="the openvino package is not installed"
)
needs_bf16 = pytest.mark.skipif(
    not _openvino.native_bfloat16(), reason="this CPU has no native bfloat16 (AMX / BF16)"
)


def test_bfloat16_runs_the_float32_file() -> None:
    assert precision_file("nanodet.onnx", "bfloat16") == "nanodet.onnx"


def test_auto_follows_the_cpu(monkeypatch) -> None:
    monkeypatch.setattr(_openvino, "native_bfloat16", lambda: True)
    assert resolve_precision("auto") == "bfloat16"
    monkeypatch.setattr(_openvino, "native_bfloat16", lambda: False)
    assert resolve_precision("auto") == "float32"
    assert resolve_precision("int8") == "int8"
    with pytest.raises(InputError, match="unknown precision 'fp8'"):
        resolve_precision("fp8")


def test_bfloat16_is_refused_without_native_support(monkeypatch) -> None:
    monkeypatch.setattr(_openvino, "native_bfloat16", lambda: False)
    with pytest.raises(InputError, match="no native bfloat16"):
        make_session(bundled_model("nanodet.onnx"), 1, precision="bfloat16")


@needs_openvino
def test_a_file_that_is_not_onnx_is_one_line_error(tmp_path) -> None:
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    with pytest.raises(InputError, match=r"bad\.onnx.*not a loadable ONNX model"):
        _openvino.OpenVinoSession(bad, 1, "float32")


@needs_openvino
def test_session_has_the_onnxruntime_shape_of_inputs_and_outputs() -> None:
    path = bundled_model("efficientnet_lite0.onnx")
    ov = _openvino.OpenVinoSession(path, 1, "float32")
    ort = make_session(path, 1)
    assert [(i.name, i.type) for i in ov.get_inputs()] == [
        (i.name, i.type) for i in ort.get_inputs()
    ]
    assert ov.get_inputs()[0].shape[1:] == [3, 224, 224]
    assert isinstance(ov.get_inputs()[0].shape[0], str)  # the dynamic batch
    assert [o.name for o in ov.get_outputs()] == [o.name for o in ort.get_outputs()]
    x = np.random.default_rng(0).random((2, 3, 224, 224), dtype=np.float32)
    name = ort.get_inputs()[0].name
    a, b = ort.run(None, {name: x})[0], ov.run(None, {name: x})[0]
    # OpenVINO float32 is the same arithmetic up to summation order.
    np.testing.assert_allclose(b, a, atol=1e-3)
    out = ov.get_outputs()[0].name
    np.testing.assert_array_equal(ov.run([out], {name: x})[0], b)
    with pytest.raises(InputError, match="no output 'nope'"):
        ov.run(["nope"], {name: x})


@needs_bf16
def test_bfloat16_nanodet_finds_what_float32_finds() -> None:
    from fallguard.eval.quantization import box_matches
    from fallguard.models.detector import load_detector
    from fallguard.models.sample_images import chelsea_frame, coffee_frame

    det32 = load_detector("nanodet", precision="float32")
    det16 = load_detector("nanodet", precision="bfloat16")
    assert det16.precision == "bfloat16" and det32.precision == "float32"
    for framed in (chelsea_frame(), coffee_frame()):
        a, b = det32.detect(framed.rgb), det16.detect(framed.rgb)
        assert a and box_matches(a, b) == len(a) == len(b)
        # bfloat16 keeps 8 mantissa bits: scores move by a few hundredths at most.
        for d32, d16 in zip(
            sorted(a, key=lambda d: d.score), sorted(b, key=lambda d: d.score), strict=True
        ):
            assert abs(d32.score - d16.score) < 0.05


@needs_bf16
def test_bfloat16_classifier_logits_near_float32() -> None:
    from fallguard.models.classifier import Classifier
    from fallguard.models.sample_images import chelsea_frame

    crop = chelsea_frame().rgb[130:350, 160:480]
    p32 = Classifier(precision="float32").probabilities([crop])
    p16 = Classifier(precision="bfloat16").probabilities([crop])
    assert int(np.argmax(p32)) == int(np.argmax(p16))
    assert float(np.abs(p32 - p16).max()) < 0.1


def test_a_bfloat16_detector_beside_the_depth_path_gets_one_core(monkeypatch) -> None:
    from fallguard.pipeline import PipelineConfig

    monkeypatch.setattr(_openvino, "native_bfloat16", lambda: True)
    assert PipelineConfig().detector_threads_used() == 1
    assert PipelineConfig(parallel_paths=False).detector_threads_used() == 2
    assert PipelineConfig(detector_threads=2).detector_threads_used() == 2
    assert PipelineConfig(detector_precision="float32", threads=3).detector_threads_used() == 3
    monkeypatch.setattr(_openvino, "native_bfloat16", lambda: False)
    assert PipelineConfig().detector_threads_used() == 2


@needs_bf16
def test_mixed_classifier_reruns_exactly_the_near_ties_in_float32() -> None:
    from fallguard.models.classifier import Classifier
    from fallguard.models.sample_images import chelsea_frame, coffee_frame

    crops = [chelsea_frame().rgb[130:350, 160:480], coffee_frame().rgb[100:380, 150:490]]
    crops.append(np.full((64, 64, 3), 127, np.uint8))  # nothing in it: a near-tie
    p32 = Classifier(precision="float32").probabilities(crops)
    p16 = Classifier(precision="bfloat16").probabilities(crops)
    # Margin 1 re-runs every crop, 0 none: float32's and bfloat16's own numbers.
    np.testing.assert_array_equal(
        Classifier(precision="mixed", rerun_margin=1.0).probabilities(crops), p32
    )
    np.testing.assert_array_equal(
        Classifier(precision="mixed", rerun_margin=0.0).probabilities(crops), p16
    )
    top2 = np.sort(p16, axis=1)[:, -2:]
    unsure = top2[:, 1] - top2[:, 0] < 0.02
    got = Classifier(precision="mixed").probabilities(crops)
    assert unsure.any() and not unsure.all()
    np.testing.assert_array_equal(got[unsure], p32[unsure])
    np.testing.assert_array_equal(got[~unsure], p16[~unsure])


def test_auto_is_mixed_for_the_classifier_and_refused_for_nanodet(monkeypatch) -> None:
    from fallguard.models.detector import load_detector

    monkeypatch.setattr(_openvino, "native_bfloat16", lambda: True)
    assert resolve_precision("auto", reduced="mixed") == "mixed"
    monkeypatch.setattr(_openvino, "native_bfloat16", lambda: False)
    assert resolve_precision("auto", reduced="mixed") == "float32"
    with pytest.raises(InputError, match="mixed is the classifier's"):
        load_detector("nanodet", precision="mixed")
