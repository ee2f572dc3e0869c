"""``Pipeline.warm_up``: every model input shape a sequence will use is run once before the
first frame, and nothing of a frame's result changes by it."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from fallguard.pipeline import Pipeline, PipelineConfig
from fallguard.sim import NoiseModel, paper_scene, render


class _Recorder:
    """Runs the real session and records the batch size of each run."""

    def __init__(self, session: Any) -> None:
        self.session = session
        self.batches: list[int] = []

    def run(self, names: Any, feeds: dict[str, np.ndarray]) -> Any:
        self.batches.append(int(next(iter(feeds.values())).shape[0]))
        return self.session.run(names, feeds)

    def __getattr__(self, name: str) -> Any:
        return getattr(self.session, name)


def _without_timings(result: Any) -> str:
    doc = result.to_json()
    doc.pop("timings_ms")
    return json.dumps(doc, sort_keys=True, default=str)


@pytest.fixture(scope="module")
def paper_frame() -> Any:
    return render(paper_scene(), noise=NoiseModel(), seed=0)[0]


def test_warm_up_runs_every_batch_size_naming_can_give() -> None:
    pipeline = Pipeline(PipelineConfig())
    clf = pipeline.classifier
    assert clf is not None
    clf.session = main = _Recorder(clf.session)
    check = None
    if clf.check_session is not None:  # mixed precision: the float32 re-run session too
        clf.check_session = check = _Recorder(clf.check_session)
    ms = pipeline.warm_up()
    assert ms > 0.0
    sizes = list(range(1, pipeline.naming.max_objects + 1))
    assert main.batches == sizes
    if check is not None:
        assert check.batches == sizes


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
