"""The annotated real frames under changes a robot meets: camera roll, depth holes, a dim room.

Each annotated frame of ../shared/data is changed, run through the default pipeline and
scored as ``fallguard eval real`` scores it (`fallguard.eval.real_floor.score_frame`):

- ``roll DEG``: the camera turned about its optical axis (colour and depth rotated about
  the principal point, nearest neighbour for the depth; the annotation boxes are the
  rotated boxes' bounds). A tilting head, a ramp.
- ``holes FRACTION``: that share of the depth image lost in smooth blobs about 20 px
  across (dark or shiny surfaces, sunlight, another robot's projector).
- ``dim FACTOR``: the colour image scaled by FACTOR, with sensor noise of 3 levels (a dim
  room at night); the depth is unchanged.

Prints per set the things found and the false hazards per frame (all and ``high``), and
each false hazard. Run from the repository root::

    .venv/bin/python tools/stress_real_frames.py roll 10 holes 0.25 dim 0.4
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from fallguard.eval.real_floor import (  # noqa: E402
    DEFAULT_DATA,
    AnnotatedObject,
    FrameAnnotation,
    default_folders,
    read_annotations,
    score_frame,
    summarize,
)
from fallguard.frame import Frame  # noqa: E402
from fallguard.io.sources import open_source  # noqa: E402
from fallguard.pipeline import Pipeline, PipelineConfig  # noqa: E402

HOLE_BLOB_SIGMA_PX = 8.0  # smoothing of the noise field whose top share becomes holes
DIM_NOISE_LEVELS = 3.0


def _rotated_box(box: tuple[float, ...], M: np.ndarray, w: int, h: int) -> tuple | None:
    x0, y0, x1, y1 = box
    corners = np.array([[x0, y0, 1], [x1, y0, 1], [x0, y1, 1], [x1, y1, 1]], float) @ M.T
    out = (
        max(0.0, corners[:, 0].min()),
        max(0.0, corners[:, 1].min()),
        min(float(w), corners[:, 0].max()),
        min(float(h), corners[:, 1].max()),
    )
    return out if out[2] > out[0] and out[3] > out[1] else None


def roll(frame: Frame, ann: FrameAnnotation, deg: float) -> tuple[Frame, FrameAnnotation]:
    assert frame.depth_m is not None
    h, w = frame.depth_m.shape
    k = frame.intrinsics
    M = cv2.getRotationMatrix2D((k.cx_px, k.cy_px), deg, 1.0)
    z = np.nan_to_num(frame.depth_m, nan=0.0).astype(np.float32)
    z = cv2.warpAffine(z, M, (w, h), flags=cv2.INTER_NEAREST, borderValue=0.0)
    z[z <= 0] = np.nan
    color = cv2.warpAffine(frame.color, M, (w, h), flags=cv2.INTER_LINEAR, borderValue=(0, 0, 0))
    objects = tuple(
        AnnotatedObject(o.label, o.kind, b)
        for o in ann.objects
        if (b := _rotated_box(o.box_px, M, w, h)) is not None
    )
    ignore = tuple(b for g in ann.ignore_px if (b := _rotated_box(g, M, w, h)) is not None)
    changed = dataclasses.replace(ann, objects=objects, ignore_px=ignore)
    return dataclasses.replace(frame, depth_m=z, color=color), changed


def holes(frame: Frame, ann: FrameAnnotation, share: float) -> tuple[Frame, FrameAnnotation]:
    assert frame.depth_m is not None
    rng = np.random.default_rng(zlib.crc32(frame.frame_id.encode()))
    field = rng.standard_normal(frame.depth_m.shape).astype(np.float32)
    field = cv2.GaussianBlur(field, (0, 0), HOLE_BLOB_SIGMA_PX)
    z = frame.depth_m.copy()
    z[field > np.quantile(field, 1.0 - share)] = np.nan
    return dataclasses.replace(frame, depth_m=z), ann


def dim(frame: Frame, ann: FrameAnnotation, factor: float) -> tuple[Frame, FrameAnnotation]:
    rng = np.random.default_rng(zlib.crc32(frame.frame_id.encode()))
    c = frame.color.astype(np.float32) * factor
    c += rng.normal(0.0, DIM_NOISE_LEVELS, c.shape)
    return dataclasses.replace(frame, color=np.clip(c, 0, 255).astype(np.uint8)), ann


CHANGES = {"roll": roll, "holes": holes, "dim": dim}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("changes", nargs="+", help="pairs: roll DEG | holes SHARE | dim FACTOR")
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    args = parser.parse_args()
    if len(args.changes) % 2 or any(c not in CHANGES for c in args.changes[::2]):
        parser.error("give pairs of a change (roll, holes, dim) and its value")
    pipeline = Pipeline(PipelineConfig())
    for name, value in zip(args.changes[::2], args.changes[1::2], strict=True):
        for folder in default_folders(args.data):
            ann = read_annotations(folder)
            source = open_source(ann.folder, camera=ann.intrinsics, depth_scale_m=ann.depth_scale_m)
            scores = []
            for record in source.records:
                if record.frame_id not in ann.frames:
                    continue
                frame, annotation = CHANGES[name](
                    source.load_record(record), ann.frames[record.frame_id], float(value)
                )
                result = pipeline.process(frame)
                score = score_frame(result.hazards, annotation)
                scores.append(score)
                for v in score.verdicts:
                    if v.outcome == "false":
                        print(f"    {record.frame_id}: false {v.label} / {v.severity} ({v.rule})")
            t = summarize(scores)
            print(
                f"{name} {value} {ann.name}: {t['found']} / {t['targets']} found, "
                f"{t['false_per_frame']:.2f} false / frame ({t['false_high_per_frame']:.2f} high)",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
