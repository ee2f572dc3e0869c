"""The FrameSource interface every reader implements, and a base class for indexed sources.

A new source (e.g. the ROS-bag reader in ``fallguard/io/rosbag.py``) needs only
``kind``, ``__len__``, ``__iter__``, ``iter_frames(skip_bad)`` and ``describe()``;
:func:`fallguard.io.sources.open_source` hands it out.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from fallguard.errors import InputError
from fallguard.frame import Frame

log = logging.getLogger(__name__)


@runtime_checkable
class FrameSource(Protocol):
    """A sequence of frames from one recording, folder or file.

    Attributes
    ----------
    kind : str
        Short name of the source type: "frame_folder", "tum", "pcd", "rosbag", ...
    errors : list of InputError
        Problems met by ``iter_frames(skip_bad=True)``, in order.
    """

    kind: str
    errors: list[InputError]

    def __len__(self) -> int:
        """Number of frames (pairs) the source holds."""
        ...

    def __iter__(self) -> Iterator[Frame]:
        """All frames in order; the first bad frame raises InputError."""
        ...

    def iter_frames(self, skip_bad: bool = False) -> Iterator[Frame]:
        """All frames in order. With ``skip_bad``, a bad frame is logged, appended to
        ``errors`` and skipped instead of raising (a robot never stops on one frame)."""
        ...

    def describe(self) -> dict[str, object]:
        """JSON-ready summary: kind, path, frames, camera and its origin, poses, ground truth."""
        ...


@dataclass
class FrameRecord:
    """Where one frame's files are; evaluators use it to find labels and ground truth.

    Attributes
    ----------
    frame_id : str
        The shared NAME of ``NAME_color.png``, ``NAME_depth.png``, ... (or a PCD stem).
    color_path, depth_path : Path or None
        Images (depth None for color-only frames).
    pose_path : Path or None
        ``NAME_pose.json`` with ``{"T_world_camera": 4x4 nested list}``.
    label_path, gt_path : Path or None
        ``NAME_label.png`` (per-pixel labels) and ``NAME_gt.json`` (simulator ground truth).
    pcd_path : Path or None
        ``NAME.pcd`` of the same capture, when present.
    timestamp_s : float
        Capture time (from the file name or the sequence index files), else 0.
    T_world_camera : ndarray (4, 4) or None
        Pose already known from the source index (e.g. TUM groundtruth.txt).
    """

    frame_id: str
    color_path: Path | None = None
    depth_path: Path | None = None
    pose_path: Path | None = None
    label_path: Path | None = None
    gt_path: Path | None = None
    pcd_path: Path | None = None
    timestamp_s: float = 0.0
    T_world_camera: np.ndarray | None = None


class IndexedSource:
    """A source whose frames are listed up front as records and loaded one by one.

    Subclasses set ``kind``, ``path`` and ``records`` and implement :meth:`load_record`.
    """

    kind: str = "indexed"

    def __init__(self, path: Path, records: list[FrameRecord]) -> None:
        self.path = path
        self.records = records
        self.errors: list[InputError] = []

    def __len__(self) -> int:
        return len(self.records)

    def load_record(self, record: FrameRecord) -> Frame:
        raise NotImplementedError

    def __getitem__(self, index: int) -> Frame:
        return self.load_record(self.records[index])

    def __iter__(self) -> Iterator[Frame]:
        return self.iter_frames(skip_bad=False)

    def iter_frames(self, skip_bad: bool = False) -> Iterator[Frame]:
        for record in self.records:
            try:
                frame = self.load_record(record)
            except InputError as exc:
                if not skip_bad:
                    raise
                self._skip(exc)
                continue
            except Exception as exc:  # a decoder bug must not stop the robot either
                if not skip_bad:
                    raise
                self._skip(
                    InputError(
                        record.color_path or record.pcd_path or record.frame_id,
                        f"unexpected {exc.__class__.__name__}: {exc}",
                    )
                )
                continue
            yield frame

    def _skip(self, exc: InputError) -> None:
        self.errors.append(exc)
        log.warning("skipping bad frame: %s", exc)

    def describe(self) -> dict[str, object]:
        recs = self.records
        return {
            "kind": self.kind,
            "path": str(self.path),
            "frames": len(recs),
            "frame_ids": [r.frame_id for r in recs[:3]] + (["..."] if len(recs) > 3 else []),
            "color_only_frames": sum(r.depth_path is None and r.pcd_path is None for r in recs),
            "poses": sum(r.pose_path is not None or r.T_world_camera is not None for r in recs),
            "label_files": sum(r.label_path is not None for r in recs),
            "ground_truth_files": sum(r.gt_path is not None for r in recs),
        }
