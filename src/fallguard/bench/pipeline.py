"""Whole-pipeline speed per 640x480 frame: both paths, naming, fusion, rules; the paper's
stack and the sequence mode in the same run.

    fallguard bench pipeline [--pipeline-scenes 4] [--sequence-frames 60] [--no-paper-stack]

Targets (2-core machine): median over the bench frames <= 40 ms, no frame above 60 ms;
sequences <= 30 ms per frame; the whole pipeline >= 25x faster than the paper's detector
alone (YOLOv3-spp 608 through OpenCV). Frames: the simulated paper scene, random clutter
scenes and a person lying on the floor (rendered once, then processed repeatedly), and the
real frames of ../shared/data when present. The settings are timed interleaved (each
repeat runs every setting once, in turn) so that a load change on a shared machine hits
them alike; compare them within one run. Per-stage medians come from ``DetectionResult.timings_ms``.

The same run times the machine's references (NanoDet alone, a fixed numpy kernel), so that
runs on different machines can be compared, and prints the load average. The ratio to the
paper's detector is the median over rounds of one detector run and, right after it, the
default on every bench frame.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

DESCRIPTION = "whole pipeline per 640x480 frame (both paths, naming, fusion, rules)"
TARGET_MS = 40.0
TARGET_MAX_MS = 60.0
SEQUENCE_TARGET_MS = 30.0
TARGET_SPEEDUP = 25.0
RANDOM_SCENES = 4
SEQUENCE_FRAMES = 60
SHARED = Path(__file__).resolve().parents[3].parent / "shared" / "data"
TUM_DEPTH_SCALE_M = 0.0002
#: The numpy reference kernel: a float64 matrix product of this size.
KERNEL_N = 384
#: Crops the paper's stack classifies per frame (one call each, as in the paper).
PAPER_CROPS = 5
#: Rounds of the paper's detector, each followed by our default on every bench frame.
PAPER_RATIO_ROUNDS = 3


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--pipeline-scenes", type=int, default=RANDOM_SCENES, help="random scenes timed (4)"
    )
    parser.add_argument(
        "--sequence-frames",
        type=int,
        default=SEQUENCE_FRAMES,
        help="frames per simulated recording through `run` (60; 0 skips the sequences)",
    )
    parser.add_argument(
        "--no-paper-stack", action="store_true", help="skip the paper's stack (YOLOv3-spp 608)"
    )


def _frames(n_random: int) -> list[tuple[str, Any, Any]]:
    from fallguard.bench.person import LYING_DISTANCE_M
    from fallguard.eval.hazards import map_from_truth
    from fallguard.sim import NoiseModel, paper_scene, person_scene, random_scene, render

    out = []
    frame, truth = render(paper_scene(), noise=NoiseModel(), seed=0)
    out.append(("sim paper scene", frame, map_from_truth(truth)))
    # The person stage's cost: the pose model runs only on a person-like object.
    frame, truth = render(person_scene("lying", LYING_DISTANCE_M), noise=NoiseModel(), seed=1)
    out.append((f"sim person lying {LYING_DISTANCE_M} m", frame, map_from_truth(truth)))
    for k in range(n_random):
        frame, truth = render(random_scene(2000 + k), noise=NoiseModel(), seed=2000 + k)
        out.append((f"sim random {2000 + k}", frame, map_from_truth(truth)))
    floor_dir = SHARED / "pcl_floor"
    if floor_dir.is_dir():
        from fallguard.frame import CameraIntrinsics
        from fallguard.io.sources import open_source

        cam = CameraIntrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
        for frame in list(open_source(floor_dir, camera=cam).iter_frames(skip_bad=True))[:1]:
            out.append((f"real pcl_floor {frame.frame_id}", frame, None))
    tum_dir = SHARED / "tum"
    if (tum_dir / "TUM_color.png").is_file() and (tum_dir / "TUM_depth.png").is_file():
        # An office with many depth objects (two chairs cut into 19 pieces, desk clutter):
        # the fusion and rules' worst real case. TUM fr1 camera; depth PNG 5000 per metre.
        from fallguard.frame import CameraIntrinsics
        from fallguard.io.images import read_color, read_depth_png
        from fallguard.pipeline import make_frame

        cam = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)
        frame, _ = make_frame(
            read_color(tum_dir / "TUM_color.png"),
            read_depth_png(tum_dir / "TUM_depth.png", TUM_DEPTH_SCALE_M),
            cam,
            frame_id="TUM",
        )
        out.append(("real TUM office", frame, None))
    return out


#: How the bench rows name the precisions.
PRECISION_NAMES = {
    "float32": "float32",
    "int8": "INT8",
    "bfloat16": "bfloat16",
    "mixed": "mixed-precision",
}


def _settings(threads: int) -> list[tuple[str, Any]]:
    """The default and the alternatives its choices are made from."""
    from dataclasses import replace

    from fallguard.models.paths import resolve_precision, runnable_precisions
    from fallguard.pipeline import PipelineConfig

    base = PipelineConfig(threads=threads)
    other_threads = threads if base.detector_threads_used() == 1 else 1
    out = [
        ("default", base),
        ("all depth objects classified", replace(base, classify_matched_objects=True)),
        ("no person stage", replace(base, find_people=False)),
        ("serial paths", replace(base, parallel_paths=False)),
        ("parallel, classify while detecting", replace(base, classify_while_detecting=True)),
        (
            f"parallel, {other_threads}-thread detector",
            replace(base, detector_threads=other_threads),
        ),
        ("parallel, 1-thread classifier", replace(base, classifier_threads=1)),
        # Each model on one core: less CPU per forward pass (no thread hand-offs), and
        # classifying while detecting puts the classifier on the core the depth path frees.
        ("parallel, 1-thread models", replace(base, detector_threads=1, classifier_threads=1)),
        (
            "parallel, classify while detecting, 1-thread models",
            replace(base, classify_while_detecting=True, detector_threads=1, classifier_threads=1),
        ),
    ]
    for field, filename, what in (
        ("detector_precision", "nanodet.onnx", "detector"),
        ("classifier_precision", "efficientnet_lite0.onnx", "classifier"),
    ):
        classifier = what == "classifier"
        reduced = "mixed" if classifier else "bfloat16"
        default = resolve_precision(getattr(base, field), reduced)
        for other in runnable_precisions(filename, classifier):
            if other != default:
                overrides: dict[str, Any] = {field: other}
                out.append((f"{PRECISION_NAMES[other]} {what}", replace(base, **overrides)))
    return out


def _time_interleaved(
    pipelines: list[Any], frame: Any, repeats: int, warmup: int
) -> list[tuple[list[float], list[float], dict[str, list[float]]]]:
    """Wall times (ms), process CPU times (ms, all threads: the work done, which a busy
    machine inflates less than the wall time) and stage times of each pipeline on
    `frame`, run in turn."""
    for _ in range(max(0, warmup)):
        for p in pipelines:
            p.process(frame)
    out: list[tuple[list[float], list[float], dict[str, list[float]]]] = [
        ([], [], {}) for _ in pipelines
    ]
    for _ in range(max(1, repeats)):
        for p, (walls, cpus, stages) in zip(pipelines, out, strict=True):
            t0, c0 = time.perf_counter(), time.process_time()
            result = p.process(frame)
            walls.append((time.perf_counter() - t0) * 1e3)
            cpus.append((time.process_time() - c0) * 1e3)
            for k, v in result.timings_ms.items():
                stages.setdefault(k, []).append(v)
    return out


def _references(args: argparse.Namespace) -> list[dict[str, Any]]:
    """NanoDet alone on the chelsea frame and a fixed numpy kernel."""
    from fallguard.bench._timing import measurement, time_ms
    from fallguard.models.detector import DetectorConfig, load_detector
    from fallguard.models.paths import runnable_precisions
    from fallguard.models.sample_images import chelsea_frame

    frame = chelsea_frame().rgb
    det = load_detector(
        "nanodet", precision="float32", config=DetectorConfig(intra_op_threads=args.threads)
    )
    rng = np.random.default_rng(0)
    a, b = rng.random((KERNEL_N, KERNEL_N)), rng.random((KERNEL_N, KERNEL_N))
    extra = []
    if "bfloat16" in runnable_precisions("nanodet.onnx"):
        det16 = load_detector(
            "nanodet", precision="bfloat16", config=DetectorConfig(intra_op_threads=args.threads)
        )
        extra.append(
            measurement(
                "NanoDet bfloat16 alone (OpenVINO, chelsea frame)",
                time_ms(lambda: det16.detect(frame), args.repeats, args.warmup),
            )
        )
    return [
        measurement(
            "reference: NanoDet float32 alone (chelsea frame)",
            time_ms(lambda: det.detect(frame), args.repeats, args.warmup),
        ),
        measurement(
            f"reference: numpy {KERNEL_N}x{KERNEL_N} float64 matmul",
            time_ms(lambda: a @ b, 5 * args.repeats, args.warmup),
        ),
        *extra,
    ]


def _paper_stack(
    args: argparse.Namespace, frame: Any, ours_ms: Callable[[], float]
) -> tuple[list[dict[str, Any]], float, float]:
    """The paper's stack on `frame`: YOLOv3-spp 608 (OpenCV DNN, generated weights of the
    right size: the cost does not depend on their values), EfficientNet-Lite0 float32 per
    crop (one call each) and the Open3D depth baseline; rows, the detector's median and
    the median over rounds of its time over ``ours_ms()`` (our default's median frame
    time, measured right after each detector run: this host's speed drifts by a third
    within minutes, so the ratio comes from neighbouring measurements)."""
    import cv2

    from fallguard.bench._timing import measurement, summarize_ms, time_ms
    from fallguard.bench.models import DARKNET_CFG, DARKNET_INPUT_PX
    from fallguard.models.classifier import Classifier
    from fallguard.models.darknet import DarknetDetector
    from fallguard.models.darknet_cfg import write_generated_weights
    from fallguard.models.detector import DetectorConfig

    what = f"paper: YOLOv3-spp {DARKNET_INPUT_PX}, OpenCV DNN (gen. weights)"
    if not DARKNET_CFG.is_file():
        skipped = [{"what": what, "skipped": f"{DARKNET_CFG} absent (apt darknet)"}]
        return skipped, float("nan"), float("nan")
    cv2.setNumThreads(args.threads)
    rows = []
    repeats = max(1, min(args.repeats, 3))
    with tempfile.TemporaryDirectory(prefix="fallguard-bench-") as tmp:
        weights = write_generated_weights(DARKNET_CFG, Path(tmp) / "generated.weights")
        det = DarknetDetector(DARKNET_CFG, weights, DetectorConfig(input_size_px=DARKNET_INPUT_PX))
        det.detect(frame.color)  # warm-up
        yolo_runs, ratios = [], []
        for _ in range(max(PAPER_RATIO_ROUNDS, repeats)):
            t0 = time.perf_counter()
            det.detect(frame.color)
            yolo_runs.append((time.perf_counter() - t0) * 1e3)
            ratios.append(yolo_runs[-1] / ours_ms())
        yolo = summarize_ms(yolo_runs)
    rows.append(measurement(what, yolo))
    clf = Classifier(precision="float32", intra_op_threads=args.threads)
    crop = np.ascontiguousarray(frame.color[100:324, 100:324])
    rows.append(
        measurement(
            f"paper: classifier float32, {PAPER_CROPS} crops one by one",
            time_ms(lambda: [clf.classify(crop) for _ in range(PAPER_CROPS)], repeats, 1),
        )
    )
    try:
        from fallguard.depth.baseline_open3d import Open3DBaseline

        base = Open3DBaseline()
        rows.append(
            measurement(
                "paper: depth baseline (Open3D plane + DBSCAN)",
                time_ms(lambda: base.segment(frame), repeats, 1),
            )
        )
    except Exception as exc:  # the optional extra is missing
        rows.append({"what": "paper: depth baseline (Open3D)", "skipped": str(exc)})
    return rows, yolo["median_ms"], statistics.median(ratios)


def _load() -> float | None:
    with contextlib.suppress(OSError):
        return round(os.getloadavg()[0], 2)
    return None


def run(args: argparse.Namespace) -> dict[str, Any]:
    from fallguard.bench._timing import measurement, report, summarize_ms
    from fallguard.pipeline import Pipeline
    from fallguard.runtime import tune_process

    extra: dict[str, Any] = {"load_average_1min_start": _load()}
    results = _references(args)
    n_random = getattr(args, "pipeline_scenes", RANDOM_SCENES)
    frames = _frames(n_random)
    settings = _settings(args.threads)
    pipelines = [Pipeline(cfg) for _, cfg in settings]
    tune_process()  # as the CLI and the ROS node run it, after the models are loaded
    stage_medians: dict[str, dict[str, float]] = {}
    all_medians: dict[str, list[float]] = {s: [] for s, _ in settings}
    all_max: dict[str, float] = {s: 0.0 for s, _ in settings}
    all_cpu: dict[str, list[float]] = {s: [] for s, _ in settings}
    rows: dict[str, list[dict[str, Any]]] = {s: [] for s, _ in settings}
    for name, frame, semantic_map in frames:
        for p in pipelines:
            p.semantic_map = semantic_map
        timed = _time_interleaved(pipelines, frame, args.repeats, args.warmup)
        for (setting, _), (walls, cpus, stages) in zip(settings, timed, strict=True):
            what = f"{setting}: {name}"
            timing = summarize_ms(walls)
            row = measurement(what, timing, TARGET_MS)
            row["cpu_ms"] = round(statistics.median(cpus), 1)
            rows[setting].append(row)
            all_cpu[setting].append(row["cpu_ms"])
            stage_medians[what] = {k: round(statistics.median(v), 2) for k, v in stages.items()}
            all_medians[setting].append(timing["median_ms"])
            all_max[setting] = max(all_max[setting], timing["median_ms"])
    for setting, _ in settings:
        results += rows[setting]
    summary = {s: round(statistics.median(v), 1) for s, v in all_medians.items()}
    extra["median_of_frame_medians_ms"] = summary
    extra["median_cpu_ms"] = {s: round(statistics.median(v), 1) for s, v in all_cpu.items()}
    extra["slowest_frame_median_ms"] = {s: round(v, 1) for s, v in all_max.items()}
    default_ms = summary["default"]
    extra["targets"] = (
        f"median <= {TARGET_MS:g} ms: {'ok' if default_ms <= TARGET_MS else 'MISSED'}; "
        f"slowest frame <= {TARGET_MAX_MS:g} ms: "
        f"{'ok' if all_max['default'] <= TARGET_MAX_MS else 'MISSED'}"
    )
    if not getattr(args, "no_paper_stack", False):
        default_pipeline = pipelines[0]

        def ours_ms() -> float:
            times = []
            for _, frame, semantic_map in frames:
                default_pipeline.semantic_map = semantic_map
                t0 = time.perf_counter()
                default_pipeline.process(frame)
                times.append((time.perf_counter() - t0) * 1e3)
            return statistics.median(times)

        paper_rows, yolo_ms, ratio = _paper_stack(args, frames[0][1], ours_ms)
        results += paper_rows
        if np.isfinite(yolo_ms):
            stack_ms = sum(r.get("median_ms", 0.0) for r in paper_rows)
            extra["speedup_vs_paper_detector"] = round(ratio, 1)
            extra["speedup_vs_paper_stack"] = round(ratio * stack_ms / yolo_ms, 1)
            extra["speedup_target"] = (
                f">= {TARGET_SPEEDUP:g}x: {'ok' if ratio >= TARGET_SPEEDUP else 'MISSED'}"
            )
    n_seq = int(getattr(args, "sequence_frames", SEQUENCE_FRAMES))
    if n_seq > 0:
        from fallguard.bench._sequence import measure

        for what, figures in measure(n_seq):
            row = measurement(what, summarize_ms(figures["totals_ms"]), SEQUENCE_TARGET_MS)
            row["names_reused"] = figures["names_reused"]
            row["cpu_ms"] = round(figures["cpu_ms_per_frame"], 1)
            row["classification_median_ms"] = round(
                statistics.median(figures["classification_ms"]), 1
            )
            results.append(row)
            stage_medians[what] = {k: round(v, 2) for k, v in figures["stage_medians_ms"].items()}
    extra["load_average_1min_end"] = _load()
    return report(
        "pipeline",
        results,
        target_ms=TARGET_MS,
        stage_medians_ms=stage_medians,
        **extra,
    )
