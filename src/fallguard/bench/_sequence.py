"""Sequence mode: simulated recordings with a moving camera, timed in the loop of ``run``.

Two recordings: the paper scene with the robot driving slowly towards it while panning,
and seeded clutter with the same motion. Each is written as a ROS 1 bag (16-bit depth,
TF), then read back and processed as ``fallguard run`` does (bag source, one name cache,
the hazard map, the JSON document; without the file outputs); the per-frame times are
the pipeline's own ``timings_ms.total``. Each recording runs with the name cache (the
default) and without it (``[naming] track_recheck_frames = 0``: every frame classifies,
as a single frame does), back to back.
"""

from __future__ import annotations

import dataclasses
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

#: Frame rate of the simulated recordings, and the robot's motion per frame.
FPS = 15.0
FORWARD_M_PER_FRAME = 0.004
PAN_AMPLITUDE_DEG = 6.0
PAN_PERIOD_FRAMES = 40
CLUTTER_SEED = 2001


def _moving(scene: Any, i: int) -> Any:
    """`scene` with its camera `i` frames along the path (forward along its heading and a
    slow pan about world z)."""
    T = np.array(scene.T_world_camera, dtype=np.float64)
    forward = T[:3, 2].copy()
    forward[2] = 0.0
    forward /= max(float(np.linalg.norm(forward)), 1e-9)
    angle = np.deg2rad(PAN_AMPLITUDE_DEG * np.sin(2 * np.pi * i / PAN_PERIOD_FRAMES))
    c, s = np.cos(angle), np.sin(angle)
    pan = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    moved = T.copy()
    moved[:3, :3] = pan @ T[:3, :3]
    moved[:3, 3] = T[:3, 3] + forward * FORWARD_M_PER_FRAME * i
    return dataclasses.replace(scene, T_world_camera=moved)


def write_recording(kind: str, n_frames: int, path: Path) -> Path:
    """A bag of `n_frames` simulated frames of `kind` ("paper scene" or "clutter")."""
    from fallguard.geometry import head_camera_pose
    from fallguard.io.rosbag_writer import write_frames_bag
    from fallguard.sim import NoiseModel, paper_scene, random_scene, render

    base = paper_scene() if kind == "paper scene" else random_scene(CLUTTER_SEED)
    frames = [render(_moving(base, i), noise=NoiseModel(), seed=i)[0] for i in range(n_frames)]
    stamps = [1_700_000_000.0 + i / FPS for i in range(n_frames)]
    # TIAGo's head mount; the reader recovers T_world_camera through the TF chain.
    return write_frames_bag(path, frames, stamps, head_camera_pose(1.1, 40.0), fmt="ros1")


def run_times_ms(bag: Path, pipeline_config: Any) -> dict[str, Any]:
    """`bag` through the loop of ``fallguard run`` (source, ``Pipeline.process`` with the
    run's name cache, hazard map, JSON document): per-frame pipeline times (ms), names
    reused, the loop's CPU time per frame (ms) and each stage's median time (ms, the keys
    of ``DetectionResult.timings_ms``)."""
    from fallguard.io.rosbag import RosbagSource
    from fallguard.naming.cache import NameCache
    from fallguard.pipeline import Pipeline
    from fallguard.tracking import HazardMap

    pipeline = Pipeline(pipeline_config)
    pipeline.warm_up()  # as `fallguard run` does
    names = NameCache(pipeline_config.naming)
    hazard_map = HazardMap()
    totals, classified, reused = [], [], 0
    stages: dict[str, list[float]] = {}
    c0 = time.process_time()
    for frame in RosbagSource(bag).iter_frames(skip_bad=True):
        result = pipeline.process(frame, names=names)
        hazard_map.update(result.hazards, frame, result.floor)
        doc = result.to_json()
        totals.append(float(doc["timings_ms"]["total"]))
        classified.append(float(doc["timings_ms"].get("classification", 0.0)))
        for stage, ms in doc["timings_ms"].items():
            stages.setdefault(stage, []).append(float(ms))
        reused += len(result.names_from_things())
    cpu_ms = (time.process_time() - c0) * 1e3
    return {
        "totals_ms": totals,
        "classification_ms": classified,
        "names_reused": reused,
        "cpu_ms_per_frame": cpu_ms / max(1, len(totals)),
        "stage_medians_ms": {k: statistics.median(v) for k, v in stages.items()},
    }


def measure(n_frames: int) -> list[tuple[str, dict[str, Any]]]:
    """(what, figures) per recording and setting; see the module doc."""
    from fallguard.naming.config import NamingConfig
    from fallguard.pipeline import PipelineConfig

    out = []
    with tempfile.TemporaryDirectory(prefix="fallguard-seq-") as tmp:
        for kind in ("paper scene", "clutter"):
            bag = write_recording(kind, n_frames, Path(tmp) / f"{kind.replace(' ', '_')}.bag")
            for setting, cfg in (
                ("names once per thing", PipelineConfig()),
                ("names every frame", PipelineConfig(naming=NamingConfig(track_recheck_frames=0))),
            ):
                figures = run_times_ms(bag, cfg)
                figures["median_ms"] = statistics.median(figures["totals_ms"])
                out.append((f"sequence {kind} ({n_frames} frames), {setting}", figures))
    return out
