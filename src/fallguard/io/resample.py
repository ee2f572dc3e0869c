"""A frame as the same camera would give it in another image mode.

Depth cameras offer several modes of one sensor (a RealSense D4xx: 1280x720, 848x480,
640x480, 640x360; an OAK-D: 640x400): a centre crop to the mode's aspect, scaled. This
gives that frame from a frame of another mode, so that one annotated set tests every
resolution (``fallguard eval real --resample``, ``fallguard bench depth``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from fallguard.boxes import Box
from fallguard.errors import InputError
from fallguard.frame import CameraIntrinsics, Frame


@dataclass(frozen=True)
class Resampling:
    """The centre crop ``[x0, x0 + crop_w) x [y0, y0 + crop_h)`` of a source image scaled by
    ``scale`` to ``width_px x height_px``."""

    x0_px: int
    y0_px: int
    crop_width_px: int
    crop_height_px: int
    width_px: int
    height_px: int

    @property
    def scale(self) -> float:
        return self.width_px / self.crop_width_px

    def box(self, box_px: Box) -> Box | None:
        """A source box ``(x0, y0, x1, y1)`` (pixels, x1 / y1 exclusive) in the resampled
        image, clipped to it (outward rounding); None when it lies outside the crop."""
        f = self.scale
        x0 = int(np.floor((box_px[0] - self.x0_px) * f))
        y0 = int(np.floor((box_px[1] - self.y0_px) * f))
        x1 = int(np.ceil((box_px[2] - self.x0_px) * f))
        y1 = int(np.ceil((box_px[3] - self.y0_px) * f))
        x0, x1 = max(0, x0), min(self.width_px, x1)
        y0, y1 = max(0, y0), min(self.height_px, y1)
        if x1 <= x0 or y1 <= y0:
            return None
        return (float(x0), float(y0), float(x1), float(y1))

    def intrinsics(self, k: CameraIntrinsics) -> CameraIntrinsics:
        """`k` (the source's) cropped and scaled."""
        f = self.scale
        return CameraIntrinsics(
            k.fx_px * f,
            k.fy_px * f,
            (k.cx_px - self.x0_px) * f,
            (k.cy_px - self.y0_px) * f,
            self.width_px,
            self.height_px,
        )


def resampling(
    source_width_px: int, source_height_px: int, width_px: int, height_px: int
) -> Resampling:
    """The centre crop of a ``source_width_px x source_height_px`` image to the aspect of
    ``width_px x height_px`` and its scale to that size; InputError for a size that is not
    positive."""
    if min(source_width_px, source_height_px, width_px, height_px) <= 0:
        raise InputError("resample", f"sizes must be positive, got {width_px}x{height_px}")
    w, h = source_width_px, source_height_px
    crop_w = min(w, round(h * width_px / height_px))
    crop_h = min(h, round(crop_w * height_px / width_px))
    return Resampling((w - crop_w) // 2, (h - crop_h) // 2, crop_w, crop_h, width_px, height_px)


def resample_frame(frame: Frame, width_px: int, height_px: int) -> Frame:
    """``frame`` centre-cropped to the aspect of ``width_px x height_px`` and resized to it
    by nearest neighbour (depth values are kept, never blended across edges), with its
    intrinsics cropped and scaled: a frame of that size from the same camera and scene.
    Everything else (pose, timestamp, id, depth units) is kept."""
    h, w = frame.color.shape[:2]
    r = resampling(w, h, width_px, height_px)
    box = (slice(r.y0_px, r.y0_px + r.crop_height_px), slice(r.x0_px, r.x0_px + r.crop_width_px))
    size = (width_px, height_px)
    color = cv2.resize(frame.color[box], size, interpolation=cv2.INTER_NEAREST)
    depth = None
    if frame.depth_m is not None:
        depth = cv2.resize(frame.depth_m[box], size, interpolation=cv2.INTER_NEAREST)
    return replace(frame, color=color, depth_m=depth, intrinsics=r.intrinsics(frame.intrinsics))
