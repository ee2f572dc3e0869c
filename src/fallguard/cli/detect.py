"""``fallguard detect``: fall hazards in RGB-D frames, as a table, JSON and an image.

Two forms::

    fallguard detect --color C.png --depth D.png --camera K.json [--pose T.json]
                     [--map map.yaml] [--json out.json] [--image out.png]
    fallguard detect SOURCE [--camera K] [--map map.yaml] [--json out.json|DIR] [--image DIR]

SOURCE is anything ``fallguard info`` reads (frame folder, TUM sequence, PCD, ROS bag);
its frames are processed one by one. With several frames, ``--json`` and ``--image``
name folders (one ``NAME.json`` / ``NAME.png`` per frame) unless ``--json`` ends in
``.jsonl`` (one document per line).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Iterator

    from fallguard.frame import Frame
    from fallguard.pipeline import DetectionResult, PipelineConfig
    from fallguard.sim import GroundTruth


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    parser = subparsers.add_parser(
        "detect",
        help="detect fall hazards in RGB-D frames (both paths, fusion, rules)",
        description="Run the whole pipeline: COCO detector + depth-in-box localization, "
        "floor fit + obstacle segmentation + ImageNet naming, fusion, and the hazard rules "
        "(semantic map, heights, categories). Prints a hazard table per frame.",
    )
    parser.add_argument("source", nargs="?", help="frame folder, TUM, PCD, bag (or use --color)")
    parser.add_argument("--color", help="color image (PNG/JPEG)")
    parser.add_argument("--depth", help="16-bit depth PNG registered to the color image")
    parser.add_argument(
        "--camera", help="camera file (JSON or ROS camera_info YAML) or fx,fy,cx,cy,width,height"
    )
    parser.add_argument("--depth-scale", type=float, help="metres per depth-PNG unit")
    parser.add_argument("--pose", help='JSON file with {"T_world_camera": 4x4} (world z up)')
    parser.add_argument("--map", help="ROS map_server YAML of the home (world frame)")
    parser.add_argument("--rules", help="rule file overriding the rule defaults")
    parser.add_argument("--config", help="pipeline config TOML (PipelineConfig.from_file)")
    parser.add_argument("--detector", help="nanodet (bundled), yolo-onnx or darknet")
    parser.add_argument("--detector-path", help="model file of the detector (.onnx / .cfg)")
    parser.add_argument(
        "--localization",
        choices=("histogram", "kmeans", "double_threshold"),
        help="depth-in-box method of the RGB path",
    )
    parser.add_argument(
        "--camera-height",
        type=float,
        metavar="M",
        help="camera height above the floor (m): without a pose, a support plane at another "
        "height is not the floor (a table); with --camera-pitch also the floor-ray fallback "
        "of frames without depth",
    )
    add_sensor_argument(parser)
    parser.add_argument(
        "--camera-pitch",
        type=float,
        metavar="DEG",
        help="camera pitch below horizontal (deg), with --camera-height",
    )
    parser.add_argument("--json", dest="json_out", help="write the detections JSON here")
    parser.add_argument("--image", dest="image_out", help="write the annotated image here")
    parser.add_argument(
        "--show-ruled-out", action="store_true", help="draw ruled-out objects in the image too"
    )
    parser.add_argument("--max-frames", type=int, help="stop after this many frames")
    parser.add_argument("--quiet", action="store_true", help="no table, only the files")
    parser.set_defaults(func=run)


def hazard_table(result: DetectionResult) -> str:
    """Text table of one frame's hazards and ruled-out objects."""
    import numpy as np

    head = (
        f"{'id':>3} {'label':<18} {'category':<18} {'severity':<9} {'sources':<10} "
        f"{'dist m':>6} {'world (x, y) m':<15} reason"
    )
    rows = [f"frame {result.frame_id or '-'}: {len(result.hazards)} hazard(s)", head]
    for h in list(result.hazards) + list(result.ruled_out):
        dist = f"{np.linalg.norm(h.position_camera_m):6.2f}" if h.position_camera_m else "     -"
        world = (
            f"({h.position_world_m[0]:5.2f}, {h.position_world_m[1]:5.2f})"
            if h.position_world_m
            else "-"
        )
        sev = h.severity.value if h.is_hazard else "ruled out"
        rows.append(
            f"{h.id:>3} {h.label[:18]:<18} {h.category:<18} {sev:<9} "
            f"{'+'.join(h.sources):<10} {dist} {world:<15} {h.reason}"
        )
    for w in result.warnings:
        rows.append(f"  warning: {w}")
    t = result.timings_ms
    rows.append(
        "  time: "
        + ", ".join(f"{k} {v:.1f} ms" for k, v in t.items() if k != "total")
        + f"; total {t.get('total', float('nan')):.1f} ms"
    )
    return "\n".join(rows)


def add_sensor_argument(parser: argparse.ArgumentParser) -> None:
    """``--sensor``: the depth camera preset (``[depth] sensor``)."""
    from fallguard.depth.sensors import SENSOR_NAMES

    parser.add_argument(
        "--sensor",
        choices=SENSOR_NAMES,
        help="depth camera family: its noise prior, range and depth cleaning (default: the "
        "config's [depth] sensor, auto = guessed from the image size)",
    )


def _config(args: argparse.Namespace) -> PipelineConfig:
    """The pipeline config: ``--config`` (or the defaults) with the option overrides."""
    from fallguard.config_file import apply_overrides
    from fallguard.errors import InputError
    from fallguard.pipeline import PipelineConfig

    cfg = PipelineConfig.from_file(args.config) if args.config else PipelineConfig()
    if args.camera_pitch is not None and args.camera_height is None:
        raise InputError("--camera-pitch", "needs --camera-height")
    options = {
        "map_file": args.map,
        "rules_file": args.rules,
        "detector": args.detector,
        "detector_path": args.detector_path,
        "localization.method": args.localization,
        "localization.fallback_camera_height_m": args.camera_height,
        "localization.fallback_camera_pitch_deg": args.camera_pitch,
        "depth.sensor": args.sensor,
    }
    given = {k: v for k, v in options.items() if v is not None and v != ""}
    return apply_overrides(cfg, given, "detect options")


def _pair_frame(args: argparse.Namespace) -> tuple[Frame, list[str]]:
    """The --color/--depth/--camera frame and the warnings of degraded input."""
    from fallguard.errors import InputError
    from fallguard.io.camera_file import camera_from_spec
    from fallguard.io.folder import read_pose_json
    from fallguard.io.images import read_color, read_depth_png
    from fallguard.pipeline import make_frame

    if not args.camera:
        raise InputError("--camera", "needed with --color (camera file or fx,fy,cx,cy,w,h)")
    cam = camera_from_spec(args.camera)
    scale = args.depth_scale if args.depth_scale is not None else cam.depth_scale_m or 0.001
    color = read_color(args.color)
    depth = read_depth_png(args.depth, scale) if args.depth else None
    pose = read_pose_json(Path(args.pose)) if args.pose else None
    name = Path(args.color).stem.removesuffix("_color")
    return make_frame(
        color,
        depth,
        cam.intrinsics,
        pose,
        frame_id=name,
        source=args.depth or args.color,
        depth_scale_m=scale,
    )


def _outputs(path: str | None, n_frames_hint: int, frame_id: str, suffix: str) -> Path | None:
    if path is None:
        return None
    p = Path(path)
    if n_frames_hint == 1 and p.suffix:
        return p
    p.mkdir(parents=True, exist_ok=True)
    return p / f"{frame_id or 'frame'}{suffix}"


def _check_outputs(args: argparse.Namespace, n_frames_hint: int, jsonl: bool) -> None:
    """``--json`` and ``--image`` checked before the first frame, as `_outputs` uses them."""
    from fallguard.cli._checks import output_file, output_folder

    for value, flag, image in ((args.json_out, "--json", False), (args.image_out, "--image", True)):
        if value is None or (jsonl and not image):
            continue
        if n_frames_hint == 1 and Path(value).suffix:
            output_file(value, flag, image=image)
        else:
            output_folder(value, flag)


def run(args: argparse.Namespace) -> int:
    from fallguard.cli._checks import depth_scale, frame_count, output_file
    from fallguard.errors import InputError
    from fallguard.output.annotate import write_annotated
    from fallguard.pipeline import Pipeline
    from fallguard.runtime import tune_process

    if (args.source is None) == (args.color is None):
        raise InputError("detect", "give either SOURCE or --color (with --depth and --camera)")
    frame_count(args.max_frames)
    args.depth_scale = depth_scale(args.depth_scale)
    pipeline = Pipeline(_config(args))
    tune_process()  # the gc freeze covers the loaded models

    def frames() -> Iterator[tuple[Frame, list[str], int]]:
        if args.color:
            frame, warnings = _pair_frame(args)
            yield frame, warnings, 1
            return
        from fallguard.io.camera_file import camera_from_spec
        from fallguard.io.sources import open_source

        camera = camera_from_spec(args.camera) if args.camera else None
        source = open_source(args.source, camera=camera, depth_scale_m=args.depth_scale)
        n = len(source) if hasattr(source, "__len__") else 0
        to_do = n if args.max_frames is None or n == 0 else min(n, args.max_frames)
        if to_do != 1:  # many frames (0: not known): the first should not pay the set-up
            pipeline.warm_up()
        pose = None
        if args.pose:
            from fallguard.io.folder import read_pose_json

            pose = read_pose_json(Path(args.pose))
        for frame in source.iter_frames(skip_bad=True):
            if pose is not None and frame.T_world_camera is None:
                frame.T_world_camera = pose
            yield frame, [], n
        for err in getattr(source, "errors", []):
            print(f"fallguard detect: skipped bad frame: {err}", file=sys.stderr)

    jsonl = None
    if args.json_out and args.json_out.endswith(".jsonl"):
        output_file(args.json_out, "--json")
        Path(args.json_out).parent.mkdir(parents=True, exist_ok=True)
        jsonl = open(args.json_out, "w", encoding="utf-8")  # noqa: SIM115
    n_done = 0
    try:
        for frame, extra_warnings, n_hint in frames():
            if args.max_frames is not None and n_done >= args.max_frames:
                break
            if n_done == 0:
                _check_outputs(args, n_hint, jsonl is not None)
            result = pipeline.process(frame)
            result.warnings[:0] = extra_warnings
            n_done += 1
            doc = result.to_json()
            if jsonl is not None:
                jsonl.write(json.dumps(doc) + "\n")
            else:
                out = _outputs(args.json_out, n_hint, frame.frame_id, ".json")
                if out is not None:
                    out.parent.mkdir(parents=True, exist_ok=True)
                    out.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
            img = _outputs(args.image_out, n_hint, frame.frame_id, ".png")
            if img is not None:
                img.parent.mkdir(parents=True, exist_ok=True)
                write_annotated(str(img), frame.color, result, args.show_ruled_out)
            if not args.quiet:
                print(hazard_table(result), flush=True)
    finally:
        if jsonl is not None:
            jsonl.close()
    if n_done == 0:
        raise InputError(args.source or args.color, "no frame could be read")
    return 0


def detect_simulated(
    frame: Frame, truth: GroundTruth, out_dir: str | Path, name: str = "paper_scene"
) -> str:
    """Run the pipeline on a simulated frame with the map of its walls and furniture.

    Writes ``NAME_map.yaml`` + ``.pgm`` (the semantic map built from the truth),
    ``NAME_detections.json`` and ``NAME_annotated.png`` into ``out_dir``; returns the
    hazard table. Used by ``fallguard demo``.
    """
    from fallguard.eval.hazards import map_from_truth
    from fallguard.output.annotate import write_annotated
    from fallguard.pipeline import Pipeline, PipelineConfig
    from fallguard.rules.semantic_map import save_map
    from fallguard.runtime import tune_process

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    semantic_map = map_from_truth(truth)
    map_file = None
    if semantic_map is not None:
        map_file = str(save_map(semantic_map, out / f"{name}_map.yaml"))
    pipeline = Pipeline(PipelineConfig(map_file=map_file))
    tune_process()
    pipeline.process(frame)  # first call warms the models up; the table shows the second
    result = pipeline.process(frame)
    (out / f"{name}_detections.json").write_text(json.dumps(result.to_json(), indent=1) + "\n")
    write_annotated(str(out / f"{name}_annotated.png"), frame.color, result)
    return hazard_table(result)
