"""TUM RGB-D benchmark sequences (https://cvg.cit.tum.de/data/datasets/rgbd-dataset/file_formats).

A sequence folder holds ``rgb.txt`` and ``depth.txt`` (lines ``timestamp path``),
optionally ``groundtruth.txt`` (lines ``timestamp tx ty tz qx qy qz qw``: the pose of
the color camera's optical centre in the motion-capture world, i.e. T_world_camera);
``#`` starts a comment. Depth PNGs are 16-bit in units of 1/5000 m.

Color and depth are associated one-to-one by nearest timestamp within a tolerance;
the pose at each color timestamp is interpolated (linear translation, slerp rotation).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fallguard.errors import InputError
from fallguard.frame import CameraIntrinsics, Frame
from fallguard.io.base import FrameRecord, IndexedSource
from fallguard.io.folder import choose_camera
from fallguard.io.images import CameraLike, read_rgbd_pair

TUM_DEPTH_SCALE_M = 1.0 / 5000.0
# Largest color/depth time difference accepted as one frame (TUM's associate.py default).
DEFAULT_MAX_DT_S = 0.02
# Ground-truth poses further apart than this around a color stamp mean the tracker
# lost the camera there; no pose is given rather than a guessed one.
DEFAULT_MAX_POSE_GAP_S = 0.1
# TUM's documented default camera for the registered depth (the ROS default), used
# only when no camera file or argument is given.
TUM_DEFAULT_CAMERA = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)


def read_tum_list(path: Path) -> tuple[np.ndarray, list[str]]:
    """Timestamps (float64 seconds) and relative file paths of rgb.txt / depth.txt."""
    stamps: list[float] = []
    files: list[str] = []
    for lineno, line in enumerate(_lines(path), start=1):
        if line is None:
            continue
        parts = line.split()
        if len(parts) < 2:
            raise InputError(path, f"line {lineno}: expected 'timestamp filename'")
        try:
            stamps.append(float(parts[0]))
        except ValueError:
            raise InputError(path, f"line {lineno}: bad timestamp {parts[0]!r}") from None
        files.append(parts[1])
    return np.asarray(stamps, dtype=np.float64), files


def read_tum_groundtruth(path: Path) -> np.ndarray:
    """Rows ``timestamp tx ty tz qx qy qz qw`` of groundtruth.txt, shape (N, 8), sorted by time."""
    rows: list[list[float]] = []
    for lineno, line in enumerate(_lines(path), start=1):
        if line is None:
            continue
        parts = line.split()
        if len(parts) != 8:
            raise InputError(path, f"line {lineno}: expected 8 numbers, got {len(parts)}")
        try:
            row = [float(p) for p in parts]
        except ValueError:
            raise InputError(path, f"line {lineno}: not a number in {line!r}") from None
        if np.linalg.norm(row[4:]) == 0 or not np.isfinite(row).all():
            raise InputError(path, f"line {lineno}: invalid pose")
        rows.append(row)
    gt = np.asarray(rows, dtype=np.float64).reshape(-1, 8)
    return gt[np.argsort(gt[:, 0], kind="stable")]


def _lines(path: Path) -> list[str | None]:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(path, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, f"cannot read ({exc.__class__.__name__})") from None
    out: list[str | None] = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        out.append(line or None)
    return out


def associate(
    stamps_a: np.ndarray, stamps_b: np.ndarray, max_dt_s: float = DEFAULT_MAX_DT_S
) -> list[tuple[int, int]]:
    """One-to-one pairs (i, j) with |a_i - b_j| <= max_dt_s, closest pairs first.

    Each a is matched with one of its two temporal neighbours in b; candidates are
    accepted greedily by increasing time difference, so no index is used twice.
    Returns pairs sorted by i.
    """
    a = np.asarray(stamps_a, dtype=np.float64)
    b = np.asarray(stamps_b, dtype=np.float64)
    if len(a) == 0 or len(b) == 0:
        return []
    order_b = np.argsort(b, kind="stable")
    b_sorted = b[order_b]
    pos = np.searchsorted(b_sorted, a)
    candidates: list[tuple[float, int, int]] = []
    for i, p in enumerate(pos):
        for k in (p - 1, p, p + 1):
            if 0 <= k < len(b_sorted):
                dt = abs(a[i] - b_sorted[k])
                if dt <= max_dt_s:
                    candidates.append((dt, i, int(order_b[k])))
    candidates.sort()
    used_a: set[int] = set()
    used_b: set[int] = set()
    pairs = []
    for _, i, j in candidates:
        if i not in used_a and j not in used_b:
            used_a.add(i)
            used_b.add(j)
            pairs.append((i, j))
    return sorted(pairs)


def pose_matrix(t_xyz: np.ndarray, q_xyzw: np.ndarray) -> np.ndarray:
    """4x4 transform from a translation and a (x, y, z, w) quaternion."""
    from scipy.spatial.transform import Rotation

    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(q_xyzw).as_matrix()
    T[:3, 3] = t_xyz
    return T


def interpolate_pose(
    groundtruth: np.ndarray, t_s: float, max_gap_s: float = DEFAULT_MAX_POSE_GAP_S
) -> np.ndarray | None:
    """T_world_camera at time ``t_s`` from groundtruth rows (N, 8), or None if not covered.

    Translation is interpolated linearly and rotation by slerp between the two
    bracketing rows; a stamp within ``max_gap_s`` outside the covered span takes the
    nearest row. None when the bracketing rows are more than ``max_gap_s`` apart.
    """
    from scipy.spatial.transform import Rotation, Slerp

    if len(groundtruth) == 0:
        return None
    times = groundtruth[:, 0]
    k = int(np.searchsorted(times, t_s))
    if k == 0 or k == len(times):
        nearest = 0 if k == 0 else len(times) - 1
        if abs(times[nearest] - t_s) > max_gap_s:
            return None
        return pose_matrix(groundtruth[nearest, 1:4], groundtruth[nearest, 4:8])
    t0, t1 = times[k - 1], times[k]
    if t1 - t0 > max_gap_s:
        return None
    if t1 == t0:
        return pose_matrix(groundtruth[k, 1:4], groundtruth[k, 4:8])
    w = (t_s - t0) / (t1 - t0)
    trans = (1 - w) * groundtruth[k - 1, 1:4] + w * groundtruth[k, 1:4]
    rots = Rotation.from_quat(groundtruth[k - 1 : k + 1, 4:8])
    rot = Slerp([t0, t1], rots)([t_s])[0]
    T = np.eye(4)
    T[:3, :3] = rot.as_matrix()
    T[:3, 3] = trans
    return T


@dataclass(frozen=True)
class TumOptions:
    """Association tolerances; see the module constants for the defaults' reasons."""

    max_dt_s: float = DEFAULT_MAX_DT_S
    max_pose_gap_s: float = DEFAULT_MAX_POSE_GAP_S


def is_tum_folder(path: Path) -> bool:
    return path.is_dir() and (path / "rgb.txt").is_file() and (path / "depth.txt").is_file()


class TumSource(IndexedSource):
    """A TUM RGB-D sequence folder (rgb.txt, depth.txt, optional groundtruth.txt)."""

    kind = "tum"

    def __init__(
        self,
        folder: str | Path,
        camera: CameraLike | None = None,
        depth_scale_m: float | None = None,
        options: TumOptions | None = None,
    ) -> None:
        folder = Path(folder)
        if not is_tum_folder(folder):
            raise InputError(folder, "not a TUM sequence (needs rgb.txt and depth.txt)")
        self.options = options or TumOptions()
        rgb_t, rgb_f = read_tum_list(folder / "rgb.txt")
        dep_t, dep_f = read_tum_list(folder / "depth.txt")
        if len(rgb_t) == 0:
            raise InputError(folder / "rgb.txt", "lists no images")
        pairs = associate(rgb_t, dep_t, self.options.max_dt_s)
        if not pairs:
            raise InputError(
                folder,
                f"no color/depth pair within {self.options.max_dt_s} s "
                f"({len(rgb_t)} color, {len(dep_t)} depth stamps)",
            )
        gt_path = folder / "groundtruth.txt"
        self.groundtruth = read_tum_groundtruth(gt_path) if gt_path.is_file() else None
        records = []
        for i, j in pairs:
            T = None
            if self.groundtruth is not None:
                T = interpolate_pose(self.groundtruth, rgb_t[i], self.options.max_pose_gap_s)
            records.append(
                FrameRecord(
                    frame_id=f"{rgb_t[i]:.6f}",
                    color_path=folder / rgb_f[i],
                    depth_path=folder / dep_f[j],
                    timestamp_s=float(rgb_t[i]),
                    T_world_camera=T,
                )
            )
        self.unpaired_color = len(rgb_t) - len(pairs)
        self.camera = choose_camera(
            folder,
            camera,
            depth_scale_m,
            [],
            default_scale_m=TUM_DEPTH_SCALE_M,
            default_scale_origin="TUM default (1/5000 m)",
            required=False,
        )
        if self.camera.intrinsics is None:
            self.camera.intrinsics = TUM_DEFAULT_CAMERA
            self.camera.origin = "TUM default camera (not calibrated; pass --camera)"
        super().__init__(folder, records)

    def load_record(self, record: FrameRecord) -> Frame:
        assert record.color_path is not None and self.camera.intrinsics is not None
        frame = read_rgbd_pair(
            record.color_path,
            record.depth_path,
            self.camera.intrinsics,
            depth_scale_m=self.camera.depth_scale_m,
            frame_id=record.frame_id,
            T_world_camera=record.T_world_camera,
            timestamp_s=record.timestamp_s,
        )
        frame.meta["record"] = record
        return frame

    def describe(self) -> dict[str, object]:
        out = super().describe()
        out.update(self.camera.describe())
        out["unpaired_color_images"] = self.unpaired_color
        out["max_dt_s"] = self.options.max_dt_s
        out["groundtruth"] = self.groundtruth is not None
        return out
