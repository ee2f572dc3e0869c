"""`fallguard bench pipeline` end to end: references, settings, sequences through `run`."""

from __future__ import annotations

import json

import pytest

from fallguard.cli import main


def test_bench_pipeline_reports_references_settings_and_sequences(
    capsys: pytest.CaptureFixture[str],
) -> None:
    args = ["bench", "pipeline", "--pipeline-scenes", "0", "--repeats", "1", "--warmup", "0"]
    assert main([*args, "--sequence-frames", "3", "--no-paper-stack", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    rows = {r["what"]: r for r in rep["results"]}
    assert "reference: NanoDet float32 alone (chelsea frame)" in rows
    assert rows["default: sim paper scene"]["cpu_ms"] > 0
    assert set(rep["median_of_frame_medians_ms"]) >= {
        "default",
        "serial paths",
        "parallel, 1-thread models",
        "parallel, classify while detecting, 1-thread models",
    }
    once = rows["sequence paper scene (3 frames), names once per thing"]
    every = rows["sequence paper scene (3 frames), names every frame"]
    assert once["n"] == every["n"] == 3
    # Frames 1-2 classify each thing (confirmation), frame 3 reuses their labels.
    assert once["names_reused"] > 0 and every["names_reused"] == 0
    # Where a sequence frame's time goes: the stages of DetectionResult.timings_ms.
    stages = rep["stage_medians_ms"]["sequence paper scene (3 frames), names once per thing"]
    assert {"depth_path", "detector", "classification", "total"} <= set(stages)
    assert 0 < stages["classification"] <= stages["total"]
    assert rep["load_average_1min_start"] is not None


def test_paper_ratio_is_the_median_of_neighbouring_rounds() -> None:
    import argparse

    import numpy as np

    from fallguard.bench.models import DARKNET_CFG
    from fallguard.bench.pipeline import PAPER_RATIO_ROUNDS, _paper_stack
    from fallguard.sim import NoiseModel, paper_scene, render

    if not DARKNET_CFG.is_file():
        pytest.skip(f"{DARKNET_CFG} absent (apt darknet)")
    frame, _ = render(paper_scene(), noise=NoiseModel(), seed=0)
    ours = iter([10.0, 1000.0, 20.0, 40.0, 80.0])
    rows, yolo_ms, ratio = _paper_stack(
        argparse.Namespace(threads=2, repeats=1), frame, lambda: next(ours)
    )
    detector = rows[0]
    assert detector["what"].startswith("paper: YOLOv3-spp") and detector["n"] == PAPER_RATIO_ROUNDS
    assert yolo_ms == detector["median_ms"] and yolo_ms > 0
    # Each detector run is divided by the frame time measured right after it: the rounds
    # here are 10, 1000 and 20 ms, so the median ratio is the detector's time over 20 ms
    # to within the spread of its three runs.
    assert detector["min_ms"] / 20.0 <= ratio <= detector["max_ms"] / 20.0
    assert np.isfinite(ratio)
