"""Real photos that ship inside packages, framed like a 640x480 robot camera image.

Used by the tests, the model build tools and the benchmarks, so that all three look at the
same pixels: scikit-image's ``chelsea`` (a cat) and ``coffee`` (a cup on a saucer).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

FRAME_WIDTH_PX = 640
FRAME_HEIGHT_PX = 480
FRAME_GREY = 128  # uniform background around the pasted photo


@dataclass(frozen=True)
class FramedPhoto:
    """A photo pasted into a grey frame.

    Attributes
    ----------
    rgb : (H, W, 3) uint8
        The frame.
    photo_box_px : (x0, y0, x1, y1)
        Where the photo lies in the frame, in pixels.
    """

    rgb: np.ndarray
    photo_box_px: tuple[int, int, int, int]


def frame_photo(
    photo_rgb: np.ndarray,
    photo_width_px: int,
    frame_wh_px: tuple[int, int] = (FRAME_WIDTH_PX, FRAME_HEIGHT_PX),
) -> FramedPhoto:
    """Scale `photo_rgb` to `photo_width_px` wide (aspect kept) and centre it in a grey frame."""
    h, w = photo_rgb.shape[:2]
    new_w = int(photo_width_px)
    new_h = round(h * new_w / w)
    small = cv2.resize(photo_rgb, (new_w, new_h), interpolation=cv2.INTER_AREA)
    fw, fh = frame_wh_px
    frame = np.full((fh, fw, 3), FRAME_GREY, dtype=np.uint8)
    x0, y0 = (fw - new_w) // 2, (fh - new_h) // 2
    frame[y0 : y0 + new_h, x0 : x0 + new_w] = small
    return FramedPhoto(frame, (x0, y0, x0 + new_w, y0 + new_h))


def chelsea_frame(photo_width_px: int = 320) -> FramedPhoto:
    """scikit-image's cat photo (451x300) about 320 px wide in a grey 640x480 frame."""
    from skimage import data

    return frame_photo(data.chelsea(), photo_width_px)


def coffee_frame(photo_width_px: int = 400) -> FramedPhoto:
    """scikit-image's coffee-cup photo (600x400) in a grey 640x480 frame."""
    from skimage import data

    return frame_photo(data.coffee(), photo_width_px)
