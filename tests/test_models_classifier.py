"""EfficientNet-Lite0 ImageNet classifier (bundled ONNX) on real package photos."""

from __future__ import annotations

import numpy as np
import pytest
from skimage import data

from fallguard.errors import InputError
from fallguard.models.classifier import Classifier, load_classifier, preprocess_crops
from fallguard.models.sample_images import chelsea_frame

CAT_CLASSES = range(281, 286)  # tabby, tiger cat, Persian, Siamese, Egyptian cat


@pytest.fixture(scope="module")
def clf() -> Classifier:
    return load_classifier()


def test_chelsea_crop_is_a_cat(clf: Classifier) -> None:
    framed = chelsea_frame()
    x0, y0, x1, y1 = framed.photo_box_px
    top = clf.classify(framed.rgb[y0:y1, x0:x1], top_k=5)
    assert len(top) == 5
    assert top[0].class_id in CAT_CLASSES and top[0].probability > 0.5
    assert top[0].wordnet_id.startswith("n0212")
    probs = [c.probability for c in top]
    assert probs == sorted(probs, reverse=True) and sum(probs) <= 1.0 + 1e-9
    # The cat's other breeds follow: most of the mass is on cat classes.
    assert sum(c.probability for c in top if c.class_id in CAT_CLASSES) > 0.8


def test_coffee_is_an_espresso_cup(clf: Classifier) -> None:
    top = clf.classify(data.coffee(), top_k=3)
    assert top[0].label == "espresso" and top[0].wordnet_id == "n07920052"
    assert "cup" in [c.label for c in top]


def test_batch_equals_single_calls(clf: Classifier) -> None:
    crops = [data.chelsea(), data.coffee(), data.astronaut()[100:300, 150:300]]
    batch = clf.classify_batch(crops, top_k=2)
    assert len(batch) == 3 and all(len(r) == 2 for r in batch)
    for crop, row in zip(crops, batch, strict=True):
        single = clf.classify(crop, top_k=2)
        assert [c.class_id for c in single] == [c.class_id for c in row]
        np.testing.assert_allclose(
            [c.probability for c in single], [c.probability for c in row], atol=1e-5
        )
    assert clf.classify_batch([], top_k=3) == []


def test_preprocessing() -> None:
    crop = np.full((50, 80, 3), 255, np.uint8)
    crop[..., 2] = 127
    batch = preprocess_crops([crop, crop], 224)
    assert batch.shape == (2, 3, 224, 224) and batch.dtype == np.float32
    assert batch[0, 0].max() == pytest.approx(128 / 128) and batch[0, 2].max() == 0.0
    centre = preprocess_crops([crop], 224, center_crop=True)
    assert centre.shape == (1, 3, 224, 224)


def test_bad_inputs(clf: Classifier) -> None:
    with pytest.raises(InputError, match="crop 0"):
        clf.classify(np.zeros((10, 10), np.uint8))
    with pytest.raises(InputError, match="top_k"):
        clf.classify(data.chelsea(), top_k=0)
    with pytest.raises(InputError, match="unknown classifier"):
        load_classifier("inception-v3")
