"""A frame as a noisier depth camera would give it.

Stereo depth (RealSense D4xx, OAK-D) has a disparity error of a fraction of a pixel, so
its depth error grows with the square of the distance: ``sigma_z = z^2 * sigma_d / (f b)``
(focal length f in pixels, baseline b). The matching window makes neighbouring errors
alike, and on a floor the error shows as slow waves rather than as speckle. This adds such
an error to a recorded frame: a normal field with unit variance, made spatially correlated
by a box window of ``window_px`` and scaled by ``k_per_m * z^2`` at each pixel. With the
D415 of ``../shared/data`` (f 912 px at 1280x720, b 55 mm, a subpixel error of 0.08 px)
``k_per_m`` is about 0.0016 per metre, so 0.002 adds about that camera's own noise again.

``fallguard eval real --add-depth-noise K`` scores annotated frames with it: how the
measured-noise thresholds of the depth path (``fallguard.depth.noise``) hold on a camera
noisier than any recorded one.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, replace

import cv2
import numpy as np

from fallguard.errors import InputError
from fallguard.frame import Frame


@dataclass(frozen=True)
class ExtraDepthNoise:
    """The added error (module doc).

    Attributes
    ----------
    k_per_m : float
        ``sigma_z / z^2`` of the added error, per metre (>= 0).
    window_px : int
        Side of the box window that correlates neighbouring errors (>= 1; 1: independent).
    seed : int
        Combined with each frame's id, so a frame gets the same error in every run.
    """

    k_per_m: float
    window_px: int = 7
    seed: int = 0

    def __post_init__(self) -> None:
        if not np.isfinite(self.k_per_m) or self.k_per_m < 0:
            raise InputError("depth noise", f"k must be a finite number >= 0, got {self.k_per_m}")
        if self.window_px < 1:
            raise InputError("depth noise window", f"must be >= 1 pixel, got {self.window_px}")


def correlated_normal(shape_hw: tuple[int, int], window_px: int, seed: int) -> np.ndarray:
    """(H, W) float32 normal field with unit variance whose values are correlated over a
    ``window_px`` box (the mean of window_px^2 independent values, times window_px)."""
    rng = np.random.default_rng(seed)
    field = rng.standard_normal(shape_hw, dtype=np.float32)
    if window_px == 1:
        return field
    blurred: np.ndarray = cv2.blur(field, (window_px, window_px), borderType=cv2.BORDER_REFLECT)
    return blurred * np.float32(window_px)


def add_depth_noise(frame: Frame, noise: ExtraDepthNoise) -> Frame:
    """`frame` with the error of `noise` added to its depth (colour, pose and the rest
    unchanged; invalid depth stays invalid). A frame without depth is returned as is."""
    if frame.depth_m is None or noise.k_per_m == 0:
        return frame
    z = np.asarray(frame.depth_m, dtype=np.float32)
    seed = zlib.crc32(f"{noise.seed}:{frame.frame_id}".encode())
    field = correlated_normal(z.shape, noise.window_px, seed)
    noisy = z + np.float32(noise.k_per_m) * z * z * field
    # A pixel pushed to or behind the camera is one the camera would not report.
    noisy = np.where(np.isfinite(z) & (noisy > 0), noisy, np.float32(np.nan))
    return replace(frame, depth_m=noisy.astype(np.float32))
