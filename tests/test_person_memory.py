"""The pose verdicts of a sequence: a clear "no person" is not re-run, a person always is."""

from __future__ import annotations

import numpy as np
import pytest

from fallguard.bench._sequence import _moving
from fallguard.depth.types import DepthObject
from fallguard.depth.walls import WallConfig
from fallguard.eval.hazards import map_from_truth
from fallguard.naming.cache import NameCache
from fallguard.naming.cleared import PoseMemory
from fallguard.person.find import candidate_position_world_m
from fallguard.pipeline import Pipeline, PipelineConfig
from fallguard.sim import NoiseModel, paper_scene, person_scene, render
from fallguard.vocab.hazard import Severity


def test_a_verdict_covers_the_same_place_and_size_until_the_recheck() -> None:
    memory = PoseMemory(match_radius_m=0.25, max_size_change=1.5, recheck_frames=3)
    memory.start_frame()
    here = np.array([1.0, 2.0, 0.1])
    memory.remember(here, 1.0, 0.05)
    assert memory.seen_clear(here + np.array([0.2, 0.0, 0.0]), 1.4)
    assert not memory.seen_clear(here + np.array([0.3, 0.0, 0.0]), 1.0)  # elsewhere
    assert not memory.seen_clear(here, 1.6)  # grew: something new lies there
    assert not memory.seen_clear(here, 0.6)
    assert not memory.seen_clear(None, 1.0)  # no pose, no memory
    memory.start_frame()
    memory.start_frame()
    assert memory.seen_clear(here, 1.0)
    memory.start_frame()  # three frames after the pose run: tried again
    assert not memory.seen_clear(here, 1.0) and memory.verdicts == []
    memory.remember(None, 1.0, 0.05)
    memory.remember(here, float("nan"), 0.05)
    assert memory.verdicts == []


def test_the_memory_resumes_exactly_with_the_name_cache() -> None:
    cache = NameCache()
    cache.pose_memory.start_frame()
    cache.pose_memory.remember(np.array([0.5, -1.0, 0.2]), 1.2, 0.07)
    back = NameCache.from_json(None, cache.to_json())
    assert back.pose_memory.frame == 1
    [v] = back.pose_memory.verdicts
    assert v.position_world_m.tolist() == [0.5, -1.0, 0.2]
    assert (v.size_m, v.score, v.checked_at) == (1.2, 0.07, 1)
    assert NameCache.from_json(None, {}).pose_memory.verdicts == []


def _object(centroid_world, n_points) -> DepthObject:
    return DepthObject(
        mask=np.zeros((4, 4), bool),
        box_px=(0, 0, 1, 1),
        centroid_camera_m=np.zeros(3),
        centroid_world_m=None if centroid_world is None else np.asarray(centroid_world, float),
        extent_m=np.ones(3),
        top_height_m=0.2,
        bottom_height_m=0.0,
        footprint_area_m2=0.1,
        n_points=n_points,
        mean_color=np.zeros(3, np.uint8),
    )


def test_candidate_position_is_the_point_weighted_mean() -> None:
    objects = [_object([0.0, 0.0, 0.0], 100), _object([4.0, 0.0, 0.0], 300), _object(None, 5)]
    assert candidate_position_world_m((0, 1), objects).tolist() == [3.0, 0.0, 0.0]
    assert candidate_position_world_m((0, 2), objects) is None


class _CountingPose:
    """The pipeline's real pose model, counting its runs."""

    def __init__(self, estimator) -> None:
        self.estimator = estimator
        self.input_size_px = estimator.input_size_px
        self.runs = 0

    def estimate(self, image):
        self.runs += 1
        return self.estimator.estimate(image)


@pytest.fixture
def counted() -> tuple[Pipeline, _CountingPose]:
    # The paper scene's sofa is the furniture these tests need as a person-like candidate:
    # its front along the view's top edge must not be taken for a wall's foot (which rules
    # it out before the person stage).
    pipeline = Pipeline(PipelineConfig(walls=WallConfig(top_edge_px=-1.0)))
    pose = _CountingPose(pipeline.pose)
    pipeline.pose = pose  # type: ignore[assignment]
    return pipeline, pose


def test_furniture_the_pose_model_clearly_rejects_is_tried_once_per_recheck(counted) -> None:
    pipeline, pose = counted
    names = NameCache()
    runs, hazards = [], []
    for i in range(6):
        frame, _ = render(_moving(paper_scene(), i), noise=NoiseModel(), seed=i)
        before = pose.runs
        result = pipeline.process(frame, names=names)
        assert not [w for w in result.warnings if "person stage" in w]
        runs.append(pose.runs - before)
        hazards.append(sorted(h.label for h in result.hazards))
    # Without a map the paper scene's sofa is a person-like candidate in every frame; once
    # a pose run scored it under memory_max_score it is not run again.
    assert runs[0] >= 1 and sum(runs[3:]) == 0
    [verdict] = names.pose_memory.verdicts
    assert verdict.score < pipeline.config.person.memory_max_score
    # Single frames (no name cache) run the pose model on it every time.
    frame, _ = render(_moving(paper_scene(), 5), noise=NoiseModel(), seed=5)
    before = pose.runs
    alone = pipeline.process(frame)
    assert pose.runs > before
    assert sorted(h.label for h in alone.hazards) == hazards[5]


def test_a_lying_person_is_found_in_every_frame_of_a_sequence(counted) -> None:
    pipeline, pose = counted
    names = NameCache()
    for seed in range(3):
        frame, truth = render(person_scene("lying", 1.5), noise=NoiseModel(), seed=seed)
        pipeline.semantic_map = map_from_truth(truth)
        before = pose.runs
        result = pipeline.process(frame, names=names)
        assert pose.runs > before
        assert [h.severity for h in result.hazards if h.evidence.rule == "person"] == [
            Severity.CRITICAL
        ]
    assert names.pose_memory.verdicts == []
