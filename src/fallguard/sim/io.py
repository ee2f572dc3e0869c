"""Writing simulated frames in the frame-folder layout the readers of :mod:`fallguard.io` read.

``DIR/NAME_color.png`` (8-bit RGB), ``DIR/NAME_depth.png`` (uint16 millimetres, 0 =
invalid), ``DIR/camera.json`` (fx, fy, cx, cy, width, height, depth_scale),
``DIR/NAME_pose.json`` ({"T_world_camera": 4x4}), ``DIR/NAME_gt.json`` (the
:class:`~fallguard.sim.renderer.GroundTruth` without its id image) and
``DIR/NAME_label.png`` (uint16 instance ids, 0 = nothing hit).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from fallguard.errors import InputError
from fallguard.frame import Frame
from fallguard.sim.renderer import GroundTruth

#: Metres per unit of the written depth PNGs (millimetres, as Kinect-class drivers write).
DEPTH_SCALE_M = 0.001


def _write_camera(path: Path, frame: Frame) -> None:
    try:
        from fallguard.io.camera_file import write_camera_json
    except ImportError:  # the readers' writer is optional: write the same keys ourselves
        data = {**frame.intrinsics.to_dict(), "depth_scale": DEPTH_SCALE_M}
        path.write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
        return
    write_camera_json(path, frame.intrinsics, DEPTH_SCALE_M, extra={"note": "fallguard.sim"})


def _imwrite(path: Path, image: np.ndarray) -> None:
    if not cv2.imwrite(str(path), image):
        raise InputError(path, "could not write the image (is the folder writable?)")


def write_frame(
    out_dir: str | Path, name: str, frame: Frame, truth: GroundTruth | None = None
) -> dict[str, Path]:
    """Write one frame (and its ground truth) into ``out_dir``; returns the paths by role.

    Depth is rounded to whole millimetres; NaN and depths beyond 65.535 m become 0.
    ``camera.json`` is (re)written with this frame's intrinsics.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(out, f"cannot create the output folder ({exc.strerror or exc})") from None
    paths = {
        "color": out / f"{name}_color.png",
        "depth": out / f"{name}_depth.png",
        "camera": out / "camera.json",
        "pose": out / f"{name}_pose.json",
    }
    _imwrite(paths["color"], frame.color[:, :, ::-1])
    if frame.depth_m is not None:
        d = np.asarray(frame.depth_m, dtype=np.float64) / DEPTH_SCALE_M
        d = np.where(np.isfinite(d) & (d > 0) & (d < 65535.5), np.rint(d), 0)
        _imwrite(paths["depth"], d.astype(np.uint16))
    else:
        del paths["depth"]
    _write_camera(paths["camera"], frame)
    if frame.T_world_camera is not None:
        pose = {"T_world_camera": [[float(x) for x in row] for row in frame.T_world_camera]}
        paths["pose"].write_text(json.dumps(pose, indent=1) + "\n", encoding="utf-8")
    else:
        del paths["pose"]
    if truth is not None:
        paths["gt"] = out / f"{name}_gt.json"
        paths["label"] = out / f"{name}_label.png"
        if int(truth.instance_id.max(initial=0)) > 65535:
            raise InputError(name, "more than 65535 instances do not fit a 16-bit label image")
        _imwrite(paths["label"], truth.instance_id.astype(np.uint16))
        data = truth.to_dict()
        data["label_png"] = paths["label"].name
        paths["gt"].write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return paths


def read_ground_truth(path: str | Path) -> GroundTruth:
    """Read ``NAME_gt.json`` and, when present beside it, its ``NAME_label.png`` id image."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(path, "ground-truth file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(path, f"not a readable JSON ground-truth file ({exc})") from None
    if not isinstance(data, dict) or "instances" not in data or "intrinsics" not in data:
        raise InputError(path, "not a fallguard.sim ground-truth file (no instances/intrinsics)")
    label_name = data.get("label_png") or path.name.replace("_gt.json", "_label.png")
    label_path = path.with_name(label_name)
    ids = None
    if label_path.is_file():
        img = cv2.imread(str(label_path), cv2.IMREAD_UNCHANGED)
        if img is None or img.ndim != 2:
            raise InputError(label_path, "not a single-channel label PNG")
        ids = img.astype(np.int32)
    try:
        return GroundTruth.from_dict(data, ids)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(path, f"malformed ground truth ({exc})") from None
