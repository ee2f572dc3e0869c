"""``Pipeline.warm_up``: every model input shape a sequence will use is run once before the
first frame, and nothing of a frame's result changes by it."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from fallguard.models._openvino import OpenVinoSession, native_bfloat16
from fallguard.models.classifier import Classifier
from fallguard.pipeline import Pipeline, PipelineConfig
from fallguard.sim import NoiseModel, paper_scene, render


def _without_timings(result: Any) -> str:
    doc = result.to_json()
    doc.pop("timings_ms")
    return json.dumps(doc, sort_keys=True, default=str)


@pytest.fixture(scope="module")
def paper_frame() -> Any:
    return render(paper_scene(), noise=NoiseModel(), seed=0)[0]


@pytest.mark.skipif(not native_bfloat16(), reason="this CPU has no native bfloat16 (AMX / BF16)")
def test_warm_up_runs_every_batch_size_naming_can_give(monkeypatch) -> None:
    pipeline = Pipeline(PipelineConfig())  # mixed precision here: bfloat16 on OpenVINO
    clf = pipeline.classifier
    assert clf is not None and isinstance(clf.session, OpenVinoSession)
    batches: list[tuple[int, ...]] = []
    real_run = OpenVinoSession.run

    def run_and_record(self: OpenVinoSession, names: Any, feeds: dict[str, np.ndarray]) -> Any:
        batches.append(next(iter(feeds.values())).shape)
        return real_run(self, names, feeds)

    monkeypatch.setattr(OpenVinoSession, "run", run_and_record)
    assert pipeline.warm_up() > 0.0
    side = clf.input_size_px
    # the detector's one run (OpenVINO too), then the classifier at every batch size
    classifier_runs = [b for b in batches if b[1:] == (3, side, side)]
    assert [b[0] for b in classifier_runs] == list(range(1, pipeline.naming.max_objects + 1))


def test_warm_up_leaves_onnxruntime_sessions_alone() -> None:
    clf = Classifier(precision="float32")
    clf.warm_up(5)  # nothing to prepare: returns at once, and the session still runs
    assert clf.classify(np.zeros((40, 40, 3), np.uint8))


def test_warm_up_changes_no_result(paper_frame) -> None:
    cold = Pipeline(PipelineConfig())
    warm = Pipeline(PipelineConfig())
    warm.warm_up()
    first = _without_timings(cold.process(paper_frame))
    assert first == _without_timings(warm.process(paper_frame))
    assert json.loads(first)["hazards"]  # the paper scene has hazards to compare


def test_warm_up_without_classifier_or_person_stage(paper_frame) -> None:
    pipeline = Pipeline(PipelineConfig(classifier="none", find_people=False))
    assert pipeline.warm_up() > 0.0
    assert pipeline.process(paper_frame).hazards


@pytest.fixture
def warm_ups(monkeypatch) -> list[int]:
    """The calls of ``Pipeline.warm_up`` from here on (each still warms up)."""
    calls: list[int] = []
    real_warm_up = Pipeline.warm_up

    def counted(self: Pipeline) -> float:
        calls.append(1)
        return real_warm_up(self)

    monkeypatch.setattr(Pipeline, "warm_up", counted)
    return calls


@pytest.mark.parametrize(("n_frames", "warmed"), [(1, 0), (2, 1)])
def test_run_warms_up_for_a_sequence_only(tmp_path, warm_ups, n_frames: int, warmed: int):
    # One frame pays only the set-up of the shapes it uses: warming every shape up front
    # would cost it time and memory for nothing.
    from fallguard.cli import main
    from fallguard.sim import write_frame

    folder = tmp_path / "frames"
    for i in range(n_frames):
        frame, _ = render(paper_scene(camera_x_m=0.05 * i), seed=10 + i)
        write_frame(folder, f"f{i:03d}", frame)
    out = tmp_path / "out"
    assert main(["run", str(folder), "--out", str(out), "--quiet"]) == 0
    assert len(warm_ups) == warmed
    assert len((out / "detections.jsonl").read_text().splitlines()) == n_frames


@pytest.mark.parametrize(("max_frames", "warmed"), [(None, 1), (1, 0)])
def test_detect_warms_up_for_more_than_one_frame_to_do(
    tmp_path, warm_ups, max_frames: int | None, warmed: int
):
    from fallguard.cli import main
    from fallguard.sim import write_frame

    folder = tmp_path / "frames"
    for i in range(2):
        frame, _ = render(paper_scene(camera_x_m=0.05 * i), seed=10 + i)
        write_frame(folder, f"f{i:03d}", frame)
    out = tmp_path / "out.jsonl"
    limit = [] if max_frames is None else ["--max-frames", str(max_frames)]
    assert main(["detect", str(folder), "--json", str(out), *limit]) == 0
    assert len(warm_ups) == warmed
    assert len(out.read_text().splitlines()) == (max_frames or 2)
