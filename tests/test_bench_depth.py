"""Resampled frames (the depth benchmark, eval real --resample): the same camera and scene at
another size, and the annotation boxes with them."""

from __future__ import annotations

import numpy as np
import pytest

from depth_scenes import box, render
from fallguard.frame import CameraIntrinsics
from fallguard.io.resample import resample_frame, resampling


@pytest.mark.parametrize(("width", "height"), [(848, 480), (640, 400)])
def test_resampled_frame_is_the_same_camera_at_another_size(width, height):
    K = CameraIntrinsics(911.78, 911.78, 639.5, 359.5, 1280, 720)
    frame, _ = render([box((1.5, 0.0), (0.3, 0.2, 0.2))], height_m=0.5, pitch_deg=20.0, K=K)
    small = resample_frame(frame, width, height)
    assert small.depth_m.shape == (height, width)
    assert small.color.shape == (height, width, 3)
    k = small.intrinsics
    assert (k.width_px, k.height_px) == (width, height)
    # every depth value is one of the original's (nearest: nothing blended)
    values = set(np.unique(frame.depth_m[np.isfinite(frame.depth_m)]).tolist())
    assert set(np.unique(small.depth_m[np.isfinite(small.depth_m)]).tolist()) <= values
    # a pixel of the small frame sees the 3D point of the original pixel it came from
    crop_w = round(720 * width / height)
    f = width / crop_w
    assert k.fx_px == pytest.approx(K.fx_px * f)
    for v, u in ((height * 3 // 4, 20), (300, 400), (height - 1, width - 1)):  # on the floor
        # the source pixel of (u, v), to within the resize's rounding of u / f
        src_u = (1280 - crop_w) // 2 + u * crop_w // width
        src_v = v * 720 // height
        near = frame.depth_m[src_v - 1 : src_v + 1, src_u - 1 : src_u + 1]
        assert np.isfinite(small.depth_m[v, u]) and small.depth_m[v, u] in near
        # and its ray: the intrinsics were cropped and scaled with the image
        x_small = (u - k.cx_px) / k.fx_px
        x_orig = (src_u - K.cx_px) / K.fx_px
        assert x_small == pytest.approx(x_orig, abs=1.5 / K.fx_px)


def test_boxes_follow_the_resampling():
    r = resampling(1280, 720, 640, 480)  # crop 960x720 at x0 = 160, scale 2/3
    assert (r.x0_px, r.y0_px, r.crop_width_px, r.crop_height_px) == (160, 0, 960, 720)
    assert r.box((160, 0, 1120, 720)) == (0, 0, 640, 480)
    assert r.box((664, 394, 712, 510)) == (336, 262, 368, 340)  # outward rounding
    assert r.box((0, 0, 100, 720)) is None  # cut off with the crop
    assert r.box((100, 10, 400, 20)) == (0, 6, 160, 14)  # clipped to the crop
