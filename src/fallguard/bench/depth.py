"""Depth path timing on 640x480 frames (real mOSD and pcl_floor, simulated) against the
Open3D baseline (segment_plane + cluster_dbscan) in the same run, and on 1280x720 frames
(real RealSense D415, its own row: the grid stride follows the resolution), with the same
frames resampled to 848x480 and 640x400 (the D4xx and OAK-D sizes; ``fallguard.io.resample``).
Each resolution row also gives the CPU time per pixel.

    fallguard bench depth [--data ../shared/data] [--frames 10] [--no-open3d]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from fallguard.bench._timing import measurement, report, summarize_ms

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from fallguard.frame import Frame

DESCRIPTION = "depth path (floor + objects) vs the Open3D baseline, ms per 640x480 frame"
TARGET_MS = 20.0
TARGET_RATIO = 20.0
TARGET_720P_MS = 15.0
# Smaller stereo-camera sizes timed on the D415 frames resampled (width, height).
RESAMPLED_SIZES = ((848, 480), (640, 400))
# The shared real data beside the repository (as in the tests), or $FALLGUARD_SHARED_DATA.
DEFAULT_DATA = Path(
    os.environ.get(
        "FALLGUARD_SHARED_DATA", Path(__file__).resolve().parents[3].parent / "shared" / "data"
    )
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA, help="the shared data folder")
    parser.add_argument("--frames", type=int, default=10, help="mOSD frames to time")
    parser.add_argument("--no-open3d", action="store_true", help="skip the Open3D baseline")


def _frames(data: Path, n_mosd: int) -> list[tuple[str, Any]]:
    from fallguard.io.base import IndexedSource
    from fallguard.io.sources import open_source

    out: list[tuple[str, Any]] = []
    mosd = data / "mosd"
    if mosd.is_dir():
        src = open_source(mosd)
        assert isinstance(src, IndexedSource)  # a frame folder
        step = max(1, len(src.records) // max(1, n_mosd))
        out += [("mosd", src.load_record(r)) for r in src.records[::step][:n_mosd]]
    floor = data / "pcl_floor"
    if floor.is_dir():
        from fallguard.frame import CameraIntrinsics

        cam = CameraIntrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
        src = open_source(floor, camera=cam)
        assert isinstance(src, IndexedSource)  # a frame folder
        out += [("pcl_floor", src.load_record(r)) for r in src.records if r.depth_path]
    try:
        from fallguard.sim import render
        from fallguard.sim.scenes import paper_scene, random_scene

        out.append(("sim", render(paper_scene(), seed=0)[0]))
        out += [("sim", render(random_scene(s, 8), seed=s)[0]) for s in range(2)]
    except ImportError:
        pass
    return out


def _frames_720p(data: Path) -> list[Frame]:
    """The 1280x720 frames of ``data/realsense_d415`` (empty when absent)."""
    from fallguard.io.sources import open_source

    folder = data / "realsense_d415"
    if not folder.is_dir():
        return []
    src = open_source(folder)
    return [
        f
        for f in src.iter_frames(skip_bad=True)
        if f.depth_m is not None and f.depth_m.shape == (720, 1280)
    ]


def _resolution_rows(
    hd: Sequence[Frame], repeats: int, warmup: int
) -> tuple[list[Any], dict[str, Any]]:
    """Rows of the D415 frames at 1280x720 and resampled to ``RESAMPLED_SIZES`` (all with
    the D4xx preset), and their CPU microseconds per kilopixel."""
    from fallguard.depth.config import DepthConfig
    from fallguard.depth.obstacles import detect_obstacles
    from fallguard.io.resample import resample_frame

    d4xx = DepthConfig(sensor="realsense_d4xx")
    sets: list[tuple[str, list[Frame], float | None]] = [
        (f"1280x720 D415 ({len(hd)} frames)", list(hd), TARGET_720P_MS)
    ]
    for w, h in RESAMPLED_SIZES:
        label = f"{w}x{h} D415 resampled ({len(hd)} frames)"
        sets.append((label, [resample_frame(f, w, h) for f in hd], None))
    rows, extra = [], {}
    for label, fs, target in sets:
        cpu: list[float] = []
        samples = _time_each(lambda f: detect_obstacles(f, d4xx), fs, repeats, warmup, cpu)
        row = _row(f"fallguard depth path, {label}", samples, target)
        row["cpu_ms"] = float(np.median(cpu))
        rows.append(row)
        kpx = fs[0].intrinsics.width_px * fs[0].intrinsics.height_px / 1e3
        size = f"{fs[0].intrinsics.width_px}x{fs[0].intrinsics.height_px}"
        extra[f"cpu_us_per_kilopixel_{size}"] = round(row["cpu_ms"] * 1e3 / kpx, 1)
    return rows, extra


def _time_each(
    fn: Callable[[Frame], object],
    frames: Sequence[Frame],
    repeats: int,
    warmup: int,
    cpu: list[float] | None = None,
) -> list[float]:
    """Wall-clock ms per call; the process CPU ms go to ``cpu`` (less sensitive to other
    programs on a shared machine, but counting every thread)."""
    for _ in range(warmup):
        fn(frames[0])
    samples: list[float] = []
    for _ in range(repeats):
        for f in frames:
            c0 = time.process_time()
            t0 = time.perf_counter()
            fn(f)
            samples.append((time.perf_counter() - t0) * 1e3)
            if cpu is not None:
                cpu.append((time.process_time() - c0) * 1e3)
    return samples


def _row(what: str, samples: list[float], target_ms: float | None = None) -> dict[str, Any]:
    return measurement(what, summarize_ms(samples), target_ms)


def run(args: argparse.Namespace) -> dict[str, Any]:
    import cv2

    from fallguard.depth.obstacles import detect_obstacles

    cv2.setNumThreads(getattr(args, "threads", 2))
    frames = _frames(Path(getattr(args, "data", DEFAULT_DATA)), getattr(args, "frames", 10))
    if not frames:
        return report("depth", [{"what": "depth path", "skipped": "no frames found"}])
    repeats = max(1, min(getattr(args, "repeats", 5), 5))
    warmup = max(1, getattr(args, "warmup", 1))
    results = []
    ours: dict[str, list[float]] = {}
    cpu_ours: list[float] = []
    for kind in sorted({k for k, _ in frames}):
        fs = [f for k, f in frames if k == kind]
        ours[kind] = _time_each(lambda f: detect_obstacles(f), fs, repeats, warmup, cpu_ours)
        results.append(
            _row(f"fallguard depth path, {kind} ({len(fs)} frames)", ours[kind], TARGET_MS)
        )
    all_ours = [t for v in ours.values() for t in v]
    results.append(_row("fallguard depth path, all frames", all_ours, TARGET_MS))
    extra: dict[str, Any] = {"fallguard_cpu_ms_median": round(float(np.median(cpu_ours)), 1)}
    k0 = frames[0][1].intrinsics  # the timed frames are all one size
    extra[f"cpu_us_per_kilopixel_{k0.width_px}x{k0.height_px}"] = round(
        float(np.median(cpu_ours)) * 1e6 / (k0.width_px * k0.height_px), 1
    )
    hd = _frames_720p(Path(getattr(args, "data", DEFAULT_DATA)))
    if hd:
        rows, per_pixel = _resolution_rows(hd, repeats, warmup)
        results += rows
        extra.update(per_pixel)
    with contextlib.suppress(OSError):
        extra["load_average_1min"] = round(os.getloadavg()[0], 2)
    if not getattr(args, "no_open3d", False):
        try:
            from fallguard.depth.baseline_open3d import Open3DBaseline

            base = Open3DBaseline()
            o3d_all: list[float] = []
            cpu_o3d: list[float] = []
            o3d_by_kind: dict[str, list[float]] = {}
            for kind in sorted({k for k, _ in frames}):
                fs = [f for k, f in frames if k == kind]
                s = _time_each(base.segment, fs, min(repeats, 3), 1, cpu_o3d)
                o3d_all += s
                o3d_by_kind[kind] = s
                results.append(_row(f"Open3D plane + DBSCAN, {kind} ({len(fs)} frames)", s))
            results.append(_row("Open3D plane + DBSCAN, all frames", o3d_all))
            extra["open3d_cpu_ms_median"] = round(float(np.median(cpu_o3d)), 1)
            ratio = float(np.median(o3d_all) / np.median(all_ours))
            for kind, o3d_kind in o3d_by_kind.items():
                extra[f"speedup_{kind}"] = round(
                    float(np.median(o3d_kind) / np.median(ours[kind])), 1
                )
            extra["speedup_vs_open3d"] = round(ratio, 1)
            extra["speedup_target"] = (
                f">= {TARGET_RATIO:g}x: {'ok' if ratio >= TARGET_RATIO else 'MISSED'}"
            )
        except Exception as exc:  # the optional extra is missing
            results.append({"what": "Open3D baseline", "skipped": str(exc)})
    return report("depth", results, **extra)
