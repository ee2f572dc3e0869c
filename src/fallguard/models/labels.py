"""Label lists shipped as package data: 80 COCO names and 1000 ImageNet classes."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path

from fallguard.errors import InputError

N_COCO = 80
N_IMAGENET = 1000


@dataclass(frozen=True)
class ImageNetClass:
    """One ILSVRC-2012 class: index in the classifier output, WordNet id, short name."""

    index: int
    wordnet_id: str
    name: str


def _data_text(filename: str) -> str:
    return resources.files("fallguard").joinpath("data", filename).read_text(encoding="utf-8")


def read_names(path: str | Path) -> list[str]:
    """Class names from a text file, one per line (darknet ``.names`` style); blanks skipped."""
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except OSError as exc:
        raise InputError(p, f"cannot read label file ({exc.strerror})") from exc
    names = [line.strip() for line in lines if line.strip()]
    if not names:
        raise InputError(p, "label file has no names")
    return names


@cache
def coco_names() -> tuple[str, ...]:
    """The 80 COCO class names in detector index order (0 = person, 79 = toothbrush)."""
    names = tuple(n.strip() for n in _data_text("coco_names.txt").splitlines() if n.strip())
    assert len(names) == N_COCO, "package data coco_names.txt is damaged"
    return names


@cache
def imagenet_classes() -> tuple[ImageNetClass, ...]:
    """The 1000 ImageNet classes in classifier index order (sorted by WordNet id)."""
    rows = []
    for line in _data_text("imagenet_classes.tsv").splitlines():
        if not line.strip():
            continue
        idx, wnid, name = line.split("\t")
        rows.append(ImageNetClass(int(idx), wnid, name))
    assert [r.index for r in rows] == list(range(N_IMAGENET)), "imagenet_classes.tsv damaged"
    return tuple(rows)
