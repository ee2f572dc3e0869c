"""The baseline a robotics user would reach for: Open3D's ``segment_plane`` (RANSAC) and
``cluster_dbscan`` on the points off the plane.

Optional: needs the ``bench`` extra (``pip install -e .[bench]``). Imported only when
asked for (``fallguard eval segmentation --method open3d``, ``fallguard bench depth``).

The cloud is the full-resolution organized cloud without invalid points (every pixel
keeps its index, so clusters map back to pixel masks exactly); no downsampling, as in
the standard recipe. Parameters were tuned on the 78 mOSD frames by
``tools/tune_open3d.py`` (grid over plane distance 0.005-0.02 m, DBSCAN eps 0.005-0.02 m,
min points 5-20): best F1 at 0.01 m / 0.0075 m / 20 points.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fallguard.errors import FallguardError
from fallguard.frame import Frame
from fallguard.geometry import backproject


@dataclass(frozen=True)
class Open3DParams:
    """Parameters of the baseline (metres, points).

    plane_distance_m : RANSAC inlier distance of ``segment_plane``.
    ransac_iterations : ``num_iterations`` of ``segment_plane``.
    cluster_eps_m, cluster_min_points : ``cluster_dbscan`` neighbourhood and core size.
    min_cluster_points : clusters smaller than this are dropped (noise).
    seed : Open3D's random seed (reproducible RANSAC).
    """

    plane_distance_m: float = 0.01
    ransac_iterations: int = 1000
    cluster_eps_m: float = 0.0075
    cluster_min_points: int = 20
    min_cluster_points: int = 150
    seed: int = 0


@dataclass
class Open3DResult:
    plane_found: bool
    plane_mask: np.ndarray | None
    inlier_ratio: float
    masks: list[np.ndarray] = field(default_factory=list)


class Open3DBaseline:
    """``segment(frame) -> Open3DResult``."""

    def __init__(self, params: Open3DParams | None = None) -> None:
        try:
            import open3d as o3d
        except ImportError as exc:
            raise FallguardError(
                f"the Open3D baseline needs open3d: pip install -e '.[bench]' ({exc})"
            ) from None
        self.o3d = o3d
        self.params = params or Open3DParams()
        o3d.utility.random.seed(self.params.seed)
        o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)

    def segment(self, frame: Frame) -> Open3DResult:
        o3d, p = self.o3d, self.params
        shape = frame.shape
        if frame.depth_m is None:
            return Open3DResult(False, None, 0.0)
        pts = backproject(frame.depth_m, frame.intrinsics).reshape(-1, 3)
        idx = np.flatnonzero(np.isfinite(pts[:, 2]))
        if len(idx) < 3:
            return Open3DResult(False, None, 0.0)
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts[idx].astype(np.float64)))
        _, inliers = pcd.segment_plane(p.plane_distance_m, 3, p.ransac_iterations)
        inliers = np.asarray(inliers, dtype=np.int64)
        plane_mask = np.zeros(shape[0] * shape[1], dtype=bool)
        plane_mask[idx[inliers]] = True
        rest = np.ones(len(idx), dtype=bool)
        rest[inliers] = False
        rest_idx = idx[rest]
        masks: list[np.ndarray] = []
        if len(rest_idx):
            cloud = pcd.select_by_index(np.flatnonzero(rest).tolist())
            labels = np.asarray(cloud.cluster_dbscan(p.cluster_eps_m, p.cluster_min_points))
            if labels.size and labels.max() >= 0:
                counts = np.bincount(labels[labels >= 0])
                for k in np.flatnonzero(counts >= p.min_cluster_points):
                    m = np.zeros(shape[0] * shape[1], dtype=bool)
                    m[rest_idx[labels == k]] = True
                    masks.append(m.reshape(shape))
        return Open3DResult(True, plane_mask.reshape(shape), len(inliers) / len(idx), masks)
