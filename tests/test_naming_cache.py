"""The name cache of sequences: each thing classified once, re-checked slowly."""

from __future__ import annotations

import numpy as np
import pytest

from fallguard.depth.types import DepthObject
from fallguard.models.types import Classification
from fallguard.naming.cache import NameCache
from fallguard.naming.config import NamingConfig

SHOE = [Classification("running shoe", "n04120489", 0.8, 770)]
CAT = [Classification("tabby", "n02123045", 0.8, 281)]
UNSURE = [Classification("tabby", "n02123045", 0.3, 281)]
IDENTITY = np.eye(4)


def _obj(centroid, size_m=0.3) -> DepthObject:
    return DepthObject(
        mask=np.zeros((4, 4), dtype=bool),
        box_px=(0, 0, 2, 2),
        centroid_camera_m=np.asarray(centroid, dtype=np.float64),
        centroid_world_m=None,
        extent_m=np.array([size_m, 0.1, 0.1]),
        top_height_m=0.1,
        bottom_height_m=0.0,
        footprint_area_m2=0.03,
        n_points=300,
        mean_color=np.zeros(3, dtype=np.uint8),
    )


def _frame(cache: NameCache, objects, pose=IDENTITY, labels_now=SHOE) -> list[bool]:
    """One frame: which objects reuse a name; the others are classified as `labels_now`."""
    assigned = cache.assign(objects, pose)
    labels = [None if a.reuse else labels_now for a in assigned]
    cache.update(objects, assigned, labels, pose)
    return [a.reuse for a in assigned]


def test_a_thing_is_classified_until_confirmed_then_reused() -> None:
    cache = NameCache(NamingConfig(track_confirm_frames=2, track_recheck_frames=30))
    reuse = [_frame(cache, [_obj([0.0, 0.0, 1.0])]) for _ in range(5)]
    assert reuse == [[False], [False], [True], [True], [True]]
    assert len(cache.things) == 1


@pytest.mark.parametrize(
    ("views", "reuse"),
    [
        ([SHOE, CAT, SHOE, CAT, SHOE], [False] * 5),  # named differently each view
        ([SHOE, CAT, CAT, SHOE], [False, False, False, True]),
        ([UNSURE, UNSURE, CAT], [False, False, True]),  # twice unsure: the same name
        ([UNSURE, CAT, CAT, SHOE], [False, False, False, True]),
    ],
)
def test_reuse_needs_the_same_name_twice_in_a_row(views, reuse) -> None:
    cache = NameCache(NamingConfig(track_confirm_frames=2))
    got = [_frame(cache, [_obj([0.0, 0.0, 1.0])], labels_now=v)[0] for v in views]
    assert got == reuse


def test_reuse_follows_the_world_position_of_a_moving_camera() -> None:
    cache = NameCache(NamingConfig(track_confirm_frames=1))
    # The thing stays at world (1, 0, 0); the camera moves 0.5 m along x, so its
    # camera-frame centroid moves by -0.5 m: matched in the world, not in the camera.
    moved = np.eye(4)
    moved[0, 3] = 0.5
    assert _frame(cache, [_obj([1.0, 0.0, 0.0])]) == [False]
    assert _frame(cache, [_obj([0.5, 0.0, 0.0])], moved) == [True]
    assert _frame(cache, [_obj([1.0, 0.0, 0.0])], moved) == [False]  # 0.5 m away: new
    assert len(cache.things) == 2


@pytest.mark.parametrize(
    ("size_m", "reused"), [(0.3, True), (0.4, True), (0.44, True), (0.46, False), (0.19, False)]
)
def test_a_marked_size_change_is_classified_again(size_m: float, reused: bool) -> None:
    cache = NameCache(NamingConfig(track_confirm_frames=1, track_max_size_change=1.5))
    _frame(cache, [_obj([0.0, 0.0, 1.0], 0.3)])
    assert _frame(cache, [_obj([0.0, 0.0, 1.0], size_m)]) == [reused]


@pytest.mark.parametrize(
    ("kept", "reuse"),
    [
        # Classified at 0.3 and 1.1 m with the same name: later views at either size (or
        # within 1.5x of one) reuse it; 0.65 m is within neither.
        (4, [False, False, True, True, True, False]),
        (1, [False] * 6),  # only the last size counts: each view is 1.5x from the last
    ],
)
def test_a_size_flipping_between_named_views_reuses_the_name(kept: int, reuse: list[bool]) -> None:
    cache = NameCache(
        NamingConfig(track_confirm_frames=2, track_max_size_change=1.5, track_sizes_kept=kept)
    )
    sizes = [0.3, 1.1, 0.3, 1.0, 0.42, 0.65]
    got = [_frame(cache, [_obj([0.0, 0.0, 1.0], size)])[0] for size in sizes]
    assert got == reuse
    thing = next(iter(cache.things.values()))
    assert thing.sizes_m == ([0.3, 1.1, 0.65] if kept == 4 else [0.65])


def test_the_sizes_a_thing_was_named_at_restart_when_its_name_changes() -> None:
    cache = NameCache(NamingConfig(track_confirm_frames=1, track_sizes_kept=4))
    _frame(cache, [_obj([0.0, 0.0, 1.0], 0.3)], labels_now=SHOE)
    _frame(cache, [_obj([0.0, 0.0, 1.0], 1.0)], labels_now=SHOE)
    _frame(cache, [_obj([0.0, 0.0, 1.0], 2.0)], labels_now=CAT)  # 2x: classified, now a cat
    thing = next(iter(cache.things.values()))
    assert thing.name == "tabby" and thing.sizes_m == [2.0]
    # The shoe's sizes went with its name: 0.3 m is classified again.
    assert _frame(cache, [_obj([0.0, 0.0, 1.0], 0.3)], labels_now=CAT) == [False]


def test_names_are_rechecked_at_the_slow_rate_and_zero_turns_reuse_off() -> None:
    cache = NameCache(NamingConfig(track_confirm_frames=1, track_recheck_frames=3))
    reuse = [_frame(cache, [_obj([0.0, 0.0, 1.0])])[0] for _ in range(8)]
    assert reuse == [False, True, True, False, True, True, False, True]
    off = NameCache(NamingConfig(track_confirm_frames=1, track_recheck_frames=0))
    assert [_frame(off, [_obj([0.0, 0.0, 1.0])])[0] for _ in range(3)] == [False] * 3


def test_without_a_pose_nothing_is_reused_and_unseen_things_are_forgotten() -> None:
    cache = NameCache(NamingConfig(track_confirm_frames=1, track_forget_frames=2))
    assert [_frame(cache, [_obj([0.0, 0.0, 1.0])], None)[0] for _ in range(3)] == [False] * 3
    assert not cache.things
    _frame(cache, [_obj([0.0, 0.0, 1.0])])
    _frame(cache, [])
    assert len(cache.things) == 1
    _frame(cache, [])
    assert not cache.things


def test_one_thing_names_one_object_closest_first() -> None:
    cache = NameCache(NamingConfig(track_confirm_frames=1, track_match_radius_m=0.25))
    _frame(cache, [_obj([0.0, 0.0, 1.0])])
    assert _frame(cache, [_obj([0.2, 0.0, 1.0]), _obj([0.05, 0.0, 1.0])]) == [False, True]


class _Counting:
    """The pipeline's classifier, counting the crops it is given."""

    def __init__(self, classifier) -> None:
        self.classifier, self.crops = classifier, 0

    def classify_batch(self, crops, top_k=5):
        self.crops += len(crops)
        return self.classifier.classify_batch(crops, top_k)


def test_pipeline_sequence_classifies_each_thing_twice_then_reuses_its_labels() -> None:
    from fallguard.pipeline import Pipeline, PipelineConfig
    from fallguard.sim import NoiseModel, paper_scene, render

    frames = [
        render(paper_scene(camera_x_m=0.03 * i), noise=NoiseModel(), seed=i)[0] for i in range(6)
    ]
    pipeline = Pipeline(PipelineConfig(classify_matched_objects=True))
    counting = _Counting(pipeline.classifier)
    pipeline.classifier = counting
    cache = NameCache(pipeline.config.naming)
    crops, reused, named = [], [], []
    for k, frame in enumerate(frames):
        before = counting.crops
        result = pipeline.process(frame, names=cache)
        crops.append(counting.crops - before)
        pieces = result.names_from_things()
        reused.append(len(pieces))
        named.append(sum(bool(d.labels) for o in result.objects for d in o.depth))
        for piece in pieces:
            assert piece.labels == cache.things[piece.from_thing].labels
        if k < 2:  # nothing confirmed yet: as a single frame
            alone = pipeline.process(frame)
            assert [(h.label, h.severity) for h in result.hazards] == [
                (h.label, h.severity) for h in alone.hazards
            ]
    limit = pipeline.config.naming.max_objects
    # Of the depth pieces the 5 nearest are named, as in a single frame: classified in
    # frames 0-1 (confirmation), their labels reused from then on; a piece whose two first
    # names differed (depth noise moves the measured size) is classified once more. (In
    # frame 3 the camera has moved and the pieces on the sofa's and a cabinet's fronts
    # along the view's top edge are part of a wall, not named: 4 are left.)
    assert crops[:2] == [limit, limit]
    assert all(
        c + r == n <= limit for c, r, n in zip(crops[2:], reused[2:], named[2:], strict=True)
    )
    assert min(named) >= limit - 1
    assert sum(crops[2:]) <= 1 and crops[3:] == [0, 0, 0]
    tagged = [h.evidence.name_from_thing for h in result.hazards]
    assert sum(t is not None for t in tagged) >= 5


def test_a_cache_restored_from_json_continues_as_the_original() -> None:
    """A resumed ``fallguard run`` restores the cache from its JSON: the same reuse
    decisions and things afterwards as the cache that never stopped."""
    import json

    config = NamingConfig(track_confirm_frames=2, track_recheck_frames=30)
    cache = NameCache(config)
    steps = [([0.0, 0.0, 1.0], SHOE), ([0.01, 0.0, 1.0], SHOE), ([0.02, 0.0, 1.0], CAT)]
    for centroid, labels in steps[:2]:
        _frame(cache, [_obj(centroid), _obj([1.0, 0.0, 2.0])], labels_now=labels)
    restored = NameCache.from_json(config, json.loads(json.dumps(cache.to_json())))
    reused = []
    for centroid, labels in steps[2:] * 3:
        objects = [_obj(centroid), _obj([1.0, 0.0, 2.0])]
        reused.append(_frame(restored, objects, labels_now=labels))
        assert reused[-1] == _frame(cache, objects, labels_now=labels)
    assert reused[0] == [True, True]  # the restored things were confirmed: names reused
    assert restored.to_json() == cache.to_json()
    assert NameCache.from_json(config, {}).to_json() == NameCache(config).to_json()
