"""Choose the classifier's mixed-precision re-run margin on the calibration crops.

The mixed precision (``fallguard.models.classifier``, precision "mixed") runs every crop in
bfloat16 and runs again in float32 the crops whose two most probable classes lie within a
margin. This prints, for the calibration crops (simulated clutter and the shared mOSD
frames, ``fallguard.eval.quantization.calibration_images``) and for the held-out agreement
crops, the bfloat16 margins of the crops whose top-1 differs from float32, and per
candidate margin the share of crops re-run and the top-1 agreement with float32 that
results. The margin is chosen on the calibration rows; the agreement rows are the check
(``fallguard eval quantization --precision mixed``). Needs a CPU with native bfloat16.

Run from the repository root::

    .venv/bin/python tools/choose_rerun_margin.py [--margins 0.01 0.02 0.05]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from fallguard.eval.quantization import (  # noqa: E402
    agreement_images,
    calibration_images,
    pipeline_crops,
)
from fallguard.models.classifier import Classifier  # noqa: E402
from fallguard.pipeline.config import PipelineConfig  # noqa: E402


def _probabilities(clf: Classifier, crops: list[np.ndarray], batch: int) -> np.ndarray:
    parts = [clf.probabilities(crops[i : i + batch]) for i in range(0, len(crops), batch)]
    return np.concatenate(parts) if parts else np.zeros((0, len(clf.classes)))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--margins", type=float, nargs="+", default=[0.005, 0.01, 0.02, 0.05, 0.1])
    args = parser.parse_args()
    cfg = PipelineConfig()
    batch = cfg.naming.max_objects
    float32, bfloat16 = Classifier(precision="float32"), Classifier(precision="bfloat16")
    for name, images in (("calibration", calibration_images()), ("agreement", agreement_images())):
        crops = pipeline_crops(images, cfg)
        p32, p16 = _probabilities(float32, crops, batch), _probabilities(bfloat16, crops, batch)
        differ = p32.argmax(axis=1) != p16.argmax(axis=1)
        top2 = np.sort(p16, axis=1)[:, -2:]
        margin = top2[:, 1] - top2[:, 0]
        print(f"{name}: {len(crops)} crops, bfloat16 top-1 differs on {int(differ.sum())}")
        print("  their margins:", " ".join(f"{m:.3f}" for m in np.sort(margin[differ])))
        for m in args.margins:
            rerun = margin < m
            agree = 1.0 - float(np.count_nonzero(differ & ~rerun)) / max(1, len(crops))
            print(f"  margin {m:.3f}: {rerun.mean():.2f} of the crops re-run, top-1 {agree:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
