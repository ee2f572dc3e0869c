"""Ontology: every COCO and ImageNet class has a category; the hierarchy gives the answer."""

from __future__ import annotations

import json
from importlib import resources

import pytest

from fallguard.vocab.categories import CATEGORIES
from fallguard.vocab.ontology import category_of


def _data() -> dict:
    return json.loads(resources.files("fallguard").joinpath("data", "ontology.json").read_text())


def _imagenet() -> list[tuple[int, str, str]]:
    text = resources.files("fallguard").joinpath("data", "imagenet_classes.tsv").read_text()
    rows = [line.split("\t")[:3] for line in text.splitlines() if line.strip()]
    return [(int(i), w, n) for i, w, n in rows]


def _coco() -> list[str]:
    text = resources.files("fallguard").joinpath("data", "coco_names.txt").read_text()
    return [n.strip() for n in text.splitlines() if n.strip()]


def test_coverage_no_class_unmapped() -> None:
    data = _data()
    imagenet = _imagenet()
    assert len(imagenet) == 1000
    assert {w for _, w, _ in imagenet} == set(data["imagenet"])
    coco = _coco()
    assert len(coco) == 80 and set(coco) == set(data["coco"])
    for entry in list(data["imagenet"].values()) + list(data["coco"].values()):
        assert entry["category"] in CATEGORIES
    assert tuple(data["categories"]) == CATEGORIES
    # The hierarchy answers for most classes: fewer than 30 % fall to "other".
    n_other = sum(e["category"] == "other" for e in data["imagenet"].values())
    assert n_other < 300


def test_every_dog_and_cat_breed_and_every_animal_class_is_animal() -> None:
    imagenet = _imagenet()
    for index, wnid, name in imagenet:
        if 151 <= index <= 268 or 281 <= index <= 285 or index <= 397:
            assert category_of(wnid) == "animal", (index, name)
    # No artifact (398..) is an animal.
    assert all(category_of(w) != "animal" for i, w, _ in imagenet if i >= 398)


@pytest.mark.parametrize(
    ("label", "category"),
    [
        ("n04133789", "footwear"),  # sandal
        ("n04120489", "footwear"),  # running shoe
        ("n03680355", "footwear"),  # Loafer
        ("n07248320", "book/paper"),  # book jacket (override)
        ("n06596364", "book/paper"),  # comic book
        ("n03995372", "cable/electronics"),  # power drill
        ("n02999410", "cable/electronics"),  # chain, cable-like (override)
        ("n03642806", "cable/electronics"),  # laptop
        ("n04344873", "furniture"),  # studio couch
        ("n03376595", "furniture"),  # folding chair
        ("n02123045", "animal"),  # tabby cat
        ("n10565667", "person"),  # scuba diver
        ("n04254680", "toy"),  # soccer ball
        ("n04399382", "toy"),  # teddy bear
        ("n03983396", "bottle/cup"),  # pop bottle
        ("n02769748", "bag/container"),  # backpack
        ("n07753592", "food"),  # banana
        ("n11939491", "plant"),  # daisy
        ("n04285008", "vehicle"),  # sports car
        ("cat", "animal"),
        ("dog", "animal"),
        ("person", "person"),
        ("book", "book/paper"),
        ("couch", "furniture"),
        ("sofa", "furniture"),
        ("chair", "furniture"),
        ("diningtable", "furniture"),
        ("dining table", "furniture"),
        ("mouse", "cable/electronics"),  # COCO's mouse, not the rodent
        ("cell phone", "cable/electronics"),
        ("backpack", "bag/container"),
        ("cup", "bottle/cup"),
        ("teddy bear", "toy"),
        ("sports ball", "toy"),
        ("potted plant", "plant"),
        ("tabby", "animal"),  # ImageNet name
        ("sandal", "footwear"),
        ("a thing nobody knows", "other"),
        ("n99999999", "other"),
        # Fixtures and large appliances stand like furniture (override): never "a thing
        # on the floor" of high severity.
        ("refrigerator", "furniture"),
        ("oven", "furniture"),
        ("sink", "furniture"),
        ("toilet", "furniture"),
        ("n04070727", "furniture"),  # refrigerator
        ("n04554684", "furniture"),  # washer
        ("n02808440", "furniture"),  # bathtub
        ("n04040759", "other"),  # radiator: part of a wall when on one
        ("microwave", "cable/electronics"),  # small enough to be left on a floor
    ],
)
def test_spot_checks(label: str, category: str) -> None:
    assert category_of(label) == category


def test_wnids_used_in_spot_checks_are_the_named_classes() -> None:
    names = {w: n for _, w, n in _imagenet()}
    assert names["n04133789"] == "sandal"
    assert names["n07248320"] == "book jacket"
    assert names["n03995372"] == "power drill"
    assert names["n04344873"] == "studio couch"
    assert names["n02123045"] == "tabby"
