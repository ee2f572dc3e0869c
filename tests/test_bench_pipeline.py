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
