"""Render time of the simulator: the 640x480 paper scene with and without sensor noise.

    fallguard bench sim [--sim-frames 10]

The same measurement as ``fallguard sim paper_scene --time`` (`fallguard.sim.bench`).
"""

from __future__ import annotations

import argparse
from typing import Any

from fallguard.bench._timing import report

DESCRIPTION = "simulator render time of the 640x480 paper scene (noise on and off)"
#: Issue target: "well under a second"; a tenth of that keeps simulated evaluation cheap.
RENDER_TARGET_MS = 250.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--sim-frames", type=int, default=10, help="renders per setting")


def run(args: argparse.Namespace) -> dict[str, Any]:
    from fallguard.sim.bench import bench

    results = []
    for noise in (True, False):
        timing = bench(n_frames=args.sim_frames, noise=noise)
        results.append(
            {
                "what": f"render paper scene 640x480, noise {'on' if noise else 'off'}",
                "median_ms": timing["median_ms"],
                "min_ms": timing["min_ms"],
                "max_ms": timing["max_ms"],
                "n": timing["n_frames"],
                "median_cpu_ms": timing["median_cpu_ms"],
                "target_ms": RENDER_TARGET_MS,
                "meets_target": timing["median_ms"] <= RENDER_TARGET_MS,
            }
        )
    return report("sim", results)
