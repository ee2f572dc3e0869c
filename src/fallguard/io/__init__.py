"""Readers of RGB-D data: camera files, PNG/JPEG pairs, frame folders, TUM sequences, PCD.

Everything here is I/O at the edge: files in, :class:`fallguard.frame.Frame` out.
Every problem with an input file raises :class:`fallguard.errors.InputError` naming
the file and the problem in one line. Use :func:`open_source` to read any supported
path; the individual readers are importable from their modules.
"""

from __future__ import annotations

from fallguard.io.camera_file import (
    CameraFile,
    camera_from_spec,
    read_camera_file,
    write_camera_json,
)
from fallguard.io.folder import FrameFolderSource, PcdSource
from fallguard.io.images import read_color, read_depth_png, read_rgbd_pair
from fallguard.io.sources import FrameRecord, FrameSource, IndexedSource, open_source
from fallguard.io.tum import TumOptions, TumSource

__all__ = [
    "CameraFile",
    "FrameFolderSource",
    "FrameRecord",
    "FrameSource",
    "IndexedSource",
    "PcdSource",
    "TumOptions",
    "TumSource",
    "camera_from_spec",
    "open_source",
    "read_camera_file",
    "read_color",
    "read_depth_png",
    "read_rgbd_pair",
    "write_camera_json",
]
