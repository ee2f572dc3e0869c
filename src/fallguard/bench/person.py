"""Person stage speed per 640x480 frame: candidate selection and `find_people`.

Target (issue 15): with no person-like object in view the stage adds nothing measurable;
with one, the pose model adds <= 15 ms. Timed on simulated frames (rendered once, then
processed repeatedly): the paper scene (furniture, cats, a book, a cable: no person, but
without its map and place rules one piece of furniture has a lying body's 3D shape and is
tried) and a person lying 1.5 m ahead (its two rotations side by side: one pose run), plus
the pose model's forward pass on one crop. Each row names its candidates. The depth path
runs once per frame, untimed.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fallguard.depth.types import DepthObject, FloorPlane
    from fallguard.frame import Frame
    from fallguard.person import PersonFinding

DESCRIPTION = "person stage: find_people with and without a person-like object in view"
TARGET_MS = 15.0
LYING_DISTANCE_M = 1.5


def run(args: argparse.Namespace) -> dict[str, Any]:
    import numpy as np

    from fallguard.bench._timing import measurement, report, time_ms
    from fallguard.depth.obstacles import detect_obstacles
    from fallguard.models.pose import PoseEstimator
    from fallguard.person import depth_candidates, find_people
    from fallguard.sim import NoiseModel, paper_scene, person_scene, render

    est = PoseEstimator(intra_op_threads=args.threads, allow_spinning=False)  # as the pipeline
    frames = [
        ("sim paper scene (no person)", render(paper_scene(), noise=NoiseModel(), seed=0)[0]),
        (
            f"sim person lying {LYING_DISTANCE_M} m ahead",
            render(person_scene("lying", LYING_DISTANCE_M), noise=NoiseModel(), seed=1)[0],
        ),
    ]
    results = []
    found = {}
    for name, frame in frames:
        floor, objects = detect_obstacles(frame)

        def stage(
            frame: Frame = frame, floor: FloorPlane = floor, objects: list[DepthObject] = objects
        ) -> list[PersonFinding]:
            return find_people(frame, floor, depth_candidates(objects, frame, floor), est)

        people = stage()
        n_candidates = len(depth_candidates(objects, frame, floor))
        found[name] = [p.posture for p in people]
        results.append(
            measurement(
                f"{name}: candidates + find_people ({n_candidates} person-like candidate(s),"
                f" {len(people)} found)",
                time_ms(stage, args.repeats, args.warmup),
                TARGET_MS,
            )
        )
    crop = np.full((est.input_size_px, est.input_size_px, 3), 128, np.uint8)
    results.append(
        measurement(
            "movenet-lightning, 1 crop (pre+fwd+decode)",
            time_ms(lambda: est.estimate(crop), args.repeats, args.warmup),
        )
    )
    return report("person", results, target_ms=TARGET_MS, found=found, threads=args.threads)
