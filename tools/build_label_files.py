"""Write the label lists under src/fallguard/data from Debian's `darknet` package.

- ``coco_names.txt``: the 80 COCO detection classes, one per line, in the order COCO-trained
  detectors (NanoDet, YOLO, darknet) index them (``/usr/share/darknet/data/coco.names``).
- ``imagenet_classes.tsv``: the 1000 ILSVRC-2012 classes as ``index<TAB>wordnet_id<TAB>name``.
  Darknet lists the 1000 classes first in ``imagenet.labels.list`` (WordNet ids) and
  ``imagenet.shortnames.list`` (names) in the devkit order; classifiers trained with the
  usual folder-per-class pipelines (EfficientNet-Lite included) index them by sorted WordNet
  id, so the rows are sorted by id (row 281 is n02123045 "tabby").

Run: ``apt-get install -y darknet && .venv/bin/python tools/build_label_files.py``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DARKNET_DATA = Path("/usr/share/darknet/data")
N_IMAGENET = 1000


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--darknet-data", type=Path, default=DARKNET_DATA)
    parser.add_argument("--out", type=Path, default=REPO / "src" / "fallguard" / "data")
    args = parser.parse_args()

    coco = [n.strip() for n in (args.darknet_data / "coco.names").read_text().splitlines()]
    coco = [n for n in coco if n]
    if len(coco) != 80:
        raise SystemExit(f"coco.names has {len(coco)} names, expected 80")
    (args.out / "coco_names.txt").write_text("\n".join(coco) + "\n")

    wnids = (args.darknet_data / "imagenet.labels.list").read_text().split()[:N_IMAGENET]
    names = (args.darknet_data / "imagenet.shortnames.list").read_text().splitlines()[:N_IMAGENET]
    rows = sorted(zip(wnids, (n.strip() for n in names), strict=True))
    if len({w for w, _ in rows}) != N_IMAGENET:
        raise SystemExit("imagenet.labels.list: the first 1000 WordNet ids are not unique")
    lines = [f"{i}\t{w}\t{n}" for i, (w, n) in enumerate(rows)]
    (args.out / "imagenet_classes.tsv").write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}/coco_names.txt (80) and imagenet_classes.tsv ({N_IMAGENET})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
