"""Grid search of the Open3D baseline's parameters on a labeled folder (mOSD).

    .venv/bin/python tools/tune_open3d.py ../shared/data/mosd

Prints F1 / precision / recall per parameter set; the best set is the default of
``fallguard.depth.baseline_open3d.Open3DParams``.
"""

from __future__ import annotations

import itertools
import sys
from dataclasses import replace

from fallguard.depth.baseline_open3d import Open3DBaseline, Open3DParams
from fallguard.eval import segmentation as seg


def main(folder: str) -> None:
    # Earlier passes: plane distance 0.005 / 0.01 / 0.02 m x eps 0.01 / 0.02 m (min points
    # 10), and plane 0.005 m x eps 0.005 / 0.0075 / 0.01 m x min points 5 / 10 / 20;
    # best so far 0.01 m / 0.01 m / 10 (F1 0.784). This pass is around it:
    grid = {
        "plane_distance_m": [0.01, 0.015],
        "cluster_eps_m": [0.0075, 0.01, 0.015],
        "cluster_min_points": [10, 20],
    }
    for values in itertools.product(*grid.values()):
        params = replace(Open3DParams(), **dict(zip(grid, values, strict=True)))
        baseline = Open3DBaseline(params)

        def make(method, config_path=None, _b=baseline):
            def segment(frame):
                r = _b.segment(frame)
                return r.plane_mask, r.plane_found, r.inlier_ratio, r.masks

            return segment, {"method": "open3d"}

        seg.make_segmenter = make
        t = seg.evaluate(folder, "open3d", warmup=False)["total"]
        print(
            dict(zip(grid, values, strict=True)),
            f"F1 {t['f1']:.3f} P {t['precision']:.3f} R {t['recall']:.3f} "
            f"median {t['runtime_ms_median']:.0f} ms",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1])
