"""Render-time benchmark of the simulator (``fallguard sim paper_scene --time``)."""

from __future__ import annotations

import time

import numpy as np

from fallguard.sim.noise import NoiseModel
from fallguard.sim.renderer import render
from fallguard.sim.scene import Scene
from fallguard.sim.scenes import paper_scene


def bench(scene: Scene | None = None, n_frames: int = 10, noise: bool = True) -> dict[str, float]:
    """Time ``render`` of a scene (default: the paper scene at 640x480) over ``n_frames``.

    One untimed warm-up render comes first. Returns the median, min and max wall time and
    the median CPU time of the process, in milliseconds, plus the frame size.
    """
    scene = scene if scene is not None else paper_scene()
    model = NoiseModel() if noise else None
    render(scene, noise=model, seed=0)
    times_ms, cpu_ms = [], []
    for k in range(max(int(n_frames), 1)):
        t0, c0 = time.perf_counter(), time.process_time()
        render(scene, noise=model, seed=k)
        times_ms.append((time.perf_counter() - t0) * 1000.0)
        cpu_ms.append((time.process_time() - c0) * 1000.0)
    return {
        "scene": scene.name,
        "width_px": scene.intrinsics.width_px,
        "height_px": scene.intrinsics.height_px,
        "n_objects": len(scene.objects),
        "noise": noise,
        "n_frames": len(times_ms),
        "median_ms": float(np.median(times_ms)),
        "min_ms": float(np.min(times_ms)),
        "max_ms": float(np.max(times_ms)),
        # CPU time of this process: less sensitive to other jobs on a shared machine.
        "median_cpu_ms": float(np.median(cpu_ms)),
    }
