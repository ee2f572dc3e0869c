"""Readers on the real frames of ../shared/data: every frame loads with known values."""

from __future__ import annotations

import numpy as np
import pytest

from fallguard.frame import CameraIntrinsics
from fallguard.io import open_source
from fallguard.io.images import read_depth_png
from fallguard.io.pcd import pcd_to_frame

pytestmark = pytest.mark.shared

PCL_STAMP = "frame_20121214T142255.814212"
# The shared README's cameras for the folders without a camera file.
PCL_CAMERA = CameraIntrinsics(525.0, 525.0, 320.0, 240.0, 640, 480)
TUM_CAMERA = CameraIntrinsics(525.0, 525.0, 319.5, 239.5, 640, 480)


def test_mosd_every_frame(shared_data):
    src = open_source(shared_data / "mosd")
    assert src.kind == "frame_folder" and len(src) == 78
    ids = [r.frame_id for r in src.records]
    assert sum(i.startswith("learn") for i in ids) == 45
    assert sum(i.startswith("test") for i in ids) == 33
    assert all(r.label_path is not None for r in src.records)
    assert src.describe()["label_files"] == 78
    mins, maxs, medians = [], [], []
    for f in src.iter_frames():
        k = f.intrinsics
        assert (k.fx_px, k.fy_px, k.cx_px, k.cy_px) == (525.0, 525.0, 319.5, 239.5)
        assert f.color.shape == (480, 640, 3) and f.depth_m.dtype == np.float32
        d = f.depth_m[np.isfinite(f.depth_m)]
        mins.append(d.min())
        maxs.append(d.max())
        medians.append(np.median(d))
    assert len(mins) == 78 and not src.errors
    # Measured: all frames 0.464-1.723 m; per-frame medians 0.695-0.843 m.
    assert min(mins) == pytest.approx(0.464, abs=1e-4)
    assert max(maxs) == pytest.approx(1.723, abs=1e-4)
    assert min(medians) > 0.69 and max(medians) < 0.85


def test_mosd_first_frame_values(shared_data):
    f = next(iter(open_source(shared_data / "mosd" / "learn0_color.png")))
    d = f.depth_m
    assert f.frame_id == "learn0"
    assert np.isfinite(d).sum() == 182292
    assert (np.nanmin(d), np.nanmedian(d), np.nanmax(d)) == pytest.approx(
        (0.578, 0.782, 1.301), abs=1e-4
    )


def test_pcl_floor_pairs_with_fitted_and_given_camera(shared_data):
    src = open_source(shared_data / "pcl_floor")
    assert src.kind == "frame_folder" and len(src) == 3
    d = src.describe()
    assert d["intrinsics_from"].startswith(f"fitted to {PCL_STAMP}.pcd")
    frames = list(src)
    k = frames[0].intrinsics
    assert [k.fx_px, k.fy_px, k.cx_px, k.cy_px] == pytest.approx([525, 525, 320, 240], abs=1e-3)
    assert frames[0].timestamp_s == pytest.approx(1355494975.814212, abs=1e-6)
    assert frames[2].timestamp_s - frames[0].timestamp_s == pytest.approx(0.518183, abs=1e-6)
    measured = [(0.671, 0.878, 1.713, 271575), (0.671, 0.880, 1.731, 271395),
                (0.666, 0.875, 1.713, 271328)]  # fmt: skip
    for f, (lo, med, hi, n) in zip(frames, measured, strict=True):
        z = f.depth_m
        assert (np.nanmin(z), np.nanmedian(z), np.nanmax(z)) == pytest.approx(
            (lo, med, hi), abs=1e-4
        )
        assert np.isfinite(z).sum() == n
    given = next(iter(open_source(shared_data / "pcl_floor", camera=PCL_CAMERA)))
    assert given.intrinsics == PCL_CAMERA


def test_pcl_floor_pcd_matches_png_pair(shared_data):
    folder = shared_data / "pcl_floor"
    src = open_source(folder / f"{PCL_STAMP}.pcd")
    assert src.kind == "pcd" and len(src) == 1
    from_pcd = next(iter(src))
    png_depth = read_depth_png(folder / f"{PCL_STAMP}_depth.png", 0.001)
    pcd_depth = from_pcd.depth_m
    both = np.isfinite(png_depth) & np.isfinite(pcd_depth)
    assert both.sum() == 271575
    assert np.array_equal(np.isfinite(png_depth), np.isfinite(pcd_depth))
    assert np.abs(png_depth[both] - pcd_depth[both]).max() <= 0.001
    pair = next(iter(open_source(folder / f"{PCL_STAMP}_color.png")))
    assert np.array_equal(pair.color, from_pcd.color)
    with_camera = pcd_to_frame(folder / f"{PCL_STAMP}.pcd", PCL_CAMERA)
    assert with_camera.intrinsics == PCL_CAMERA


def test_tum_frame(shared_data):
    src = open_source(shared_data / "tum", camera=TUM_CAMERA, depth_scale_m=1 / 5000)
    assert len(src) == 1
    f = next(iter(src))
    assert f.frame_id == "TUM" and f.intrinsics == TUM_CAMERA
    d = f.depth_m
    assert np.isfinite(d).sum() == 248250
    assert (np.nanmin(d), np.nanmedian(d), np.nanmax(d)) == pytest.approx(
        (1.464, 2.415, 9.331), abs=1e-3
    )
