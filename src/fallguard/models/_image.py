"""Image resizing for network inputs and the mapping of boxes back to source pixels."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from fallguard.errors import InputError


@dataclass(frozen=True)
class BoxMapping:
    """Maps network-input pixel coordinates back to the source image.

    ``x_src = (x_net - offset_x_px) / scale_x`` (same for y), then clipped to the image.
    """

    scale_x: float
    scale_y: float
    offset_x_px: float
    offset_y_px: float
    src_width_px: int
    src_height_px: int

    def to_source(self, boxes_net: np.ndarray) -> np.ndarray:
        """(N, 4) x0, y0, x1, y1 in network pixels -> float64 source pixels, clipped."""
        b = np.asarray(boxes_net, dtype=np.float64).reshape(-1, 4).copy()
        b[:, [0, 2]] = (b[:, [0, 2]] - self.offset_x_px) / self.scale_x
        b[:, [1, 3]] = (b[:, [1, 3]] - self.offset_y_px) / self.scale_y
        b[:, [0, 2]] = np.clip(b[:, [0, 2]], 0.0, self.src_width_px)
        b[:, [1, 3]] = np.clip(b[:, [1, 3]], 0.0, self.src_height_px)
        return b


def check_rgb(image: np.ndarray, source: str = "image") -> np.ndarray:
    """Validate an HxWx3 uint8 RGB image (raise InputError otherwise)."""
    if not isinstance(image, np.ndarray) or image.ndim != 3 or image.shape[2] != 3:
        shape = getattr(image, "shape", None)
        raise InputError(source, f"expected an HxWx3 RGB image, got shape {shape}")
    if image.dtype != np.uint8:
        raise InputError(source, f"expected uint8 pixels, got {image.dtype}")
    if image.shape[0] < 2 or image.shape[1] < 2:
        raise InputError(source, f"image of {image.shape[1]}x{image.shape[0]} px is too small")
    return image


def resize_plain(image: np.ndarray, size_hw: tuple[int, int]) -> tuple[np.ndarray, BoxMapping]:
    """Stretch to (height, width) without keeping the aspect ratio."""
    h, w = image.shape[:2]
    out = cv2.resize(image, (size_hw[1], size_hw[0]), interpolation=cv2.INTER_LINEAR)
    return out, BoxMapping(size_hw[1] / w, size_hw[0] / h, 0.0, 0.0, w, h)


def letterbox(
    image: np.ndarray, size_hw: tuple[int, int], pad_value: tuple[int, int, int]
) -> tuple[np.ndarray, BoxMapping]:
    """Scale to fit (height, width) keeping the aspect ratio, pad the rest evenly."""
    h, w = image.shape[:2]
    scale = min(size_hw[0] / h, size_hw[1] / w)
    new_w, new_h = round(w * scale), round(h * scale)
    resized = cv2.resize(image, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    pad_x, pad_y = (size_hw[1] - new_w) // 2, (size_hw[0] - new_h) // 2
    # One C++ pass (a numpy fill of the whole canvas and a copy cost about 4x more).
    out = cv2.copyMakeBorder(
        resized,
        pad_y,
        size_hw[0] - new_h - pad_y,
        pad_x,
        size_hw[1] - new_w - pad_x,
        cv2.BORDER_CONSTANT,
        value=tuple(float(v) for v in pad_value),
    )
    return out, BoxMapping(new_w / w, new_h / h, float(pad_x), float(pad_y), w, h)
