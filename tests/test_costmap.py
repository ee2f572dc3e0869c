"""The ROS-free hazard costmap and marker / detection content the ROS 2 node publishes."""

from __future__ import annotations

import numpy as np
import pytest

from fallguard.errors import InputError
from fallguard.output import scene_markers
from fallguard.output.costmap import CostmapConfig, CostSource, HazardCostmap, stamp_costs
from fallguard.output.scene_markers import (
    SEVERITY_RGB,
    TENTATIVE_ALPHA,
    MarkerCache,
    MarkerMsgTypes,
    MarkerStream,
    detection_specs,
    marker_array,
    marker_changes,
    marker_specs,
)
from fallguard.tracking import TrackedHazard
from fallguard.vocab.hazard import Hazard, Severity
from marker_state import apply_array

SMALL = CostmapConfig(width_m=4.0, height_m=2.0, origin_x_m=-1.0, origin_y_m=-1.0)


def test_grid_shape_is_rows_along_y():
    assert SMALL.shape == (40, 80)
    assert HazardCostmap(SMALL).cell_of(-1.0, -1.0) == (0, 0)
    assert HazardCostmap(SMALL).cell_of(1.0, 0.5) == (30, 40)


@pytest.mark.parametrize(
    ("severity", "dist_m", "cost"),
    [
        ("critical", 0.0, 100),
        ("high", 0.2, 100),  # inside the lethal radius
        ("high", 0.3, 90 - (90 - 1) * 0.05 / 0.35),  # inflated, linear from 90
        ("high", 0.55, 90 - (90 - 1) * 0.3 / 0.35),
        ("high", 0.65, 0),  # beyond the inflation radius
        ("moderate", 0.0, 50),  # softer...
        ("moderate", 0.6, 50 - 49 * 0.6 / 0.9),  # ...and wider
        ("moderate", 0.95, 0),
        ("none", 0.0, 0),
    ],
)
def test_cost_by_severity_and_distance(severity, dist_m, cost):
    # The hazard at a cell centre; probe the cell dist_m (a multiple of the cell size) away.
    x0, y0 = 0.025, 0.025
    grid = stamp_costs(SMALL, [CostSource(x0, y0, Severity(severity))])
    row, col = HazardCostmap(SMALL).cell_of(x0 + dist_m, y0)
    assert grid[row, col] == pytest.approx(cost, abs=1e-3)


def test_overlapping_hazards_keep_the_higher_cost_and_edges_are_clipped():
    grid = stamp_costs(
        SMALL,
        [
            CostSource(0.025, 0.025, Severity.MODERATE),
            CostSource(0.325, 0.025, Severity.HIGH),
            CostSource(2.9, 0.9, Severity.HIGH),  # partly outside the grid
            CostSource(50.0, 50.0, Severity.CRITICAL),  # wholly outside
        ],
    )
    cm = HazardCostmap(SMALL)
    assert grid[cm.cell_of(0.325, 0.025)] == 100
    assert grid[cm.cell_of(0.025, 0.025)] == pytest.approx(90 - 89 * 0.05 / 0.35, abs=1e-3)
    assert grid[-1, -1] == 100
    assert grid.shape == SMALL.shape and grid.max() <= 100


def test_costs_decay_with_the_half_life_once_the_hazard_is_gone():
    cm = HazardCostmap(SMALL)
    at = cm.cell_of(0.0, 0.0)
    grid = cm.update([CostSource(0.0, 0.0, Severity.HIGH)], 10.0)
    assert grid.dtype == np.int8 and grid[at] == 100
    assert cm.update([CostSource(0.0, 0.0, Severity.HIGH)], 11.0)[at] == 100  # kept up
    assert cm.update([], 13.0)[at] == 50  # one half life (2 s)
    assert cm.update([], 12.0)[at] == 50  # an older stamp does not decay
    assert cm.update([], 17.0)[at] == 12  # 100 * 0.5**3, from the last live stamp (11 s)
    assert cm.update([], 60.0).max() == 0


@pytest.mark.parametrize(
    "bad",
    [
        {"resolution_m": 0.0},
        {"lethal_radius_m": 0.7},
        {"moderate_cost": 101},
        {"decay_half_life_s": -1.0},
    ],
)
def test_bad_costmap_settings_name_the_field(bad):
    with pytest.raises(InputError, match=next(iter(bad)) if "lethal" not in str(bad) else "infl"):
        CostmapConfig(**bad)


def _track(tid, severity, confirmed, pos=(1.0, 2.0, 0.05)):
    return TrackedHazard(
        track_id=tid,
        category="book/paper",
        label="book",
        severity=Severity(severity),
        position_world=pos,
        first_seen_s=0.0,
        last_seen_s=0.0,
        confirmed=confirmed,
    )


def test_marker_specs_sphere_and_label_per_track():
    specs = marker_specs([_track(3, "high", True), _track(4, "moderate", False)])
    assert [(s.ns, s.id, s.kind) for s in specs] == [
        ("fallguard/body", 3, "sphere"),
        ("fallguard/label", 3, "text"),
        ("fallguard/body", 4, "sphere"),
        ("fallguard/label", 4, "text"),
    ]
    assert specs[0].position_world_m == (1.0, 2.0, 0.05)
    assert specs[1].position_world_m == pytest.approx((1.0, 2.0, 0.4))
    assert specs[0].rgba == (*SEVERITY_RGB[Severity.HIGH], 0.9)
    assert specs[3].rgba[3] == TENTATIVE_ALPHA
    assert specs[1].text == "#3 book (high)" and specs[3].text == "#4 book (moderate)?"


class _Msg:
    """A stand-in message class: keyword fields, nested vectors made on first use."""

    DELETEALL, DELETE, ADD, SPHERE, TEXT_VIEW_FACING = 3, 2, 0, 2, 9

    def __init__(self, **fields):
        self.__dict__.update(fields)

    def __getattr__(self, name):
        if name == "markers":
            value = []
        elif name in ("pose", "position", "orientation", "scale", "color"):
            value = _Msg()
        else:
            raise AttributeError(name)
        setattr(self, name, value)
        return value


def _fields(m):
    p, v, c = m.pose.position, m.scale, m.color
    return (
        m.ns, m.id, m.action, m.type, m.text, m.header.stamp, m.header.frame_id,
        (p.x, p.y, p.z), m.pose.orientation.w, (v.x, v.y, v.z), (c.r, c.g, c.b, c.a),
    )  # fmt: skip


def test_marker_array_reuses_the_cached_markers_and_equals_a_fresh_array():
    types = MarkerMsgTypes(_Msg, _Msg, _Msg)
    first = [_track(3, "high", False), _track(4, "moderate", True)]
    cache = MarkerCache()
    before = marker_array(marker_specs(first), 1.0, "map", types, cache)
    moved = _track(3, "critical", True, (1.5, 2.0, 0.05))
    second = marker_specs([moved, _track(5, "high", True)])
    after = marker_array(second, 2.0, "map", types, cache)
    fresh = marker_array(second, 2.0, "map", types)
    assert [_fields(m) for m in after.markers[1:]] == [_fields(m) for m in fresh.markers[1:]]
    assert after.markers[0].action == _Msg.DELETEALL and after.markers[0].header.stamp == 2.0
    # The DELETEALL and track 3's two markers are the messages of the first call.
    assert after.markers[0] is before.markers[0]
    assert after.markers[1] is before.markers[1] and after.markers[2] is before.markers[2]
    assert after.markers[2].text == "#3 book (critical)" and after.markers[1].pose.position.x == 1.5
    assert set(cache.markers) == {(s.ns, s.id) for s in second}


TYPES = MarkerMsgTypes(_Msg, _Msg, _Msg)


def _moved(track, dx_m):
    x, y, z = track.position_world
    return _track(track.track_id, track.severity.value, track.confirmed, (x + dx_m, y, z))


def test_marker_changes_send_what_changed_and_delete_what_is_gone():
    book, cat = _track(3, "high", False), _track(4, "moderate", True)
    cache = MarkerCache()
    marker_array(marker_specs([book, cat]), 1.0, "map", TYPES, cache)

    def changes(tracks, stamp):
        return marker_changes(marker_specs(tracks), stamp, "map", TYPES, cache, 0.01)

    # Millimetres of wander: nothing is sent, the markers stay where they were drawn.
    assert changes([_moved(book, 0.004), cat], 2.0) is None
    assert changes([_moved(book, 0.008), cat], 3.0) is None
    assert cache.markers[("fallguard/body", 3)][0].position_world_m[0] == 1.0
    # 12 mm from where it was drawn: the book's sphere and label again, nothing else.
    moved = changes([_moved(book, 0.012), cat], 4.0)
    assert [(m.ns, m.id, m.action) for m in moved.markers] == [
        ("fallguard/body", 3, _Msg.ADD),
        ("fallguard/label", 3, _Msg.ADD),
    ]
    assert moved.markers[0].pose.position.x == pytest.approx(1.012)
    assert moved.markers[0].header.stamp == 4.0 and moved.markers[0].header.frame_id == "map"
    # Confirmed: same place, opaque, the "?" gone.
    confirmed = changes([_track(3, "high", True, (1.012, 2.0, 0.05)), cat], 5.0)
    assert [m.color.a for m in confirmed.markers] == [0.9, 0.9]
    assert confirmed.markers[1].text == "#3 book (high)"
    # The cat goes, a cup comes: DELETEs of the cat's two markers, then the cup's.
    cup = _track(7, "critical", True, (0.0, 0.0, 0.0))
    swapped = changes([_track(3, "high", True, (1.012, 2.0, 0.05)), cup], 6.0)
    assert [(m.ns, m.id, m.action) for m in swapped.markers] == [
        ("fallguard/body", 4, _Msg.DELETE),
        ("fallguard/label", 4, _Msg.DELETE),
        ("fallguard/body", 7, _Msg.ADD),
        ("fallguard/label", 7, _Msg.ADD),
    ]
    assert set(cache.markers) == {
        (ns, i) for ns in ("fallguard/body", "fallguard/label") for i in (3, 7)
    }


def _drawn(m):
    """What a display draws of a marker (copied: the sender reuses its messages)."""
    p, v, c = m.pose.position, m.scale, m.color
    return {
        "type": m.type,
        "text": m.text,
        "frame_id": m.header.frame_id,
        "frame_locked": m.frame_locked,
        "position": (p.x, p.y, p.z),
        "rest": (m.pose.orientation.w, v.x, v.y, v.z, c.r, c.g, c.b, c.a),
    }


def _assert_draws(state, tracks, min_move_m):
    """``state`` draws the tracks' markers: each within ``min_move_m`` of its place."""
    whole = marker_array(marker_specs(tracks), 0.0, "map", TYPES)
    want = apply_array({}, whole, _drawn)
    assert set(state) == set(want)
    for key, w in want.items():
        got = state[key]
        assert {k: v for k, v in got.items() if k != "position"} == {
            k: v for k, v in w.items() if k != "position"
        }, key
        assert np.linalg.norm(np.subtract(got["position"], w["position"])) <= min_move_m, key


def test_a_subscriber_applying_every_array_of_a_marker_stream_draws_the_tracks():
    """Tracks appear, wander, get confirmed, change severity and go, over 90 frames at
    15 Hz: after every frame, the markers a subscriber holds are the tracks' (within the
    move threshold); whole arrays exactly on the first frame and once a second."""
    rng = np.random.default_rng(5)
    stream = MarkerStream(TYPES, "map", full_period_s=1.0, min_move_m=0.01)
    tracks: dict[int, TrackedHazard] = {}
    state: dict = {}
    whole_at, empty = [], 0
    for i in range(90):
        if rng.random() < 0.15 or not tracks:
            tid = max(tracks, default=0) + 1
            tracks[tid] = _track(tid, "moderate", False, tuple(rng.uniform(-3, 3, 3)))
        if rng.random() < 0.05 and len(tracks) > 1:
            del tracks[int(rng.choice(list(tracks)))]
        for t in tracks.values():
            t.position_world = tuple(np.add(t.position_world, rng.normal(0, 0.002, 3)))
            if rng.random() < 0.05:
                t.confirmed = True
            if rng.random() < 0.03:
                t.severity = Severity.HIGH
        live = [tracks[k] for k in sorted(tracks)]
        array = stream.frame(live, float(i), 1_800_000_000.0 + i / 15.0, subscribers=1)
        if array is None:
            empty += 1
            continue
        if array.markers[0].action == _Msg.DELETEALL:
            whole_at.append(i)
        assert all(m.action != _Msg.DELETEALL for m in array.markers[1:])
        apply_array(state, array, _drawn)
        _assert_draws(state, live, 0.01)
    assert whole_at == [0, 15, 30, 45, 60, 75]
    assert empty > 20  # most frames change nothing a display would show
    # A newcomer gets the whole state at once.
    _assert_draws(apply_array({}, stream.whole(live, 99.0), _drawn), live, 0.0)


def test_a_marker_stream_builds_nothing_unsubscribed_and_all_for_a_new_subscriber(monkeypatch):
    built = []
    monkeypatch.setattr(
        scene_markers, "marker_specs", lambda *a: built.append(1) or marker_specs(*a)
    )
    stream = MarkerStream(TYPES, "map", full_period_s=1.0, min_move_m=0.01)
    tracks = [_track(3, "high", True)]

    def kind(array):
        if array is None:
            return None
        return "whole" if array.markers[0].action == _Msg.DELETEALL else "changes"

    steps = [  # (stamp s, subscribers, what is sent)
        (0.0, 0, None),
        (0.1, 1, "whole"),  # the first subscriber
        (0.2, 1, None),  # nothing changed
        (0.3, 2, "whole"),  # one more
        (0.4, 1, None),  # one left: the other has everything
        (0.5, 0, None),
        (0.6, 1, "whole"),  # a subscriber again
        (1.5, 1, None),
        (1.6, 1, "whole"),  # 1 s of image time after the last whole one
        (0.2, 1, "whole"),  # time jumped back (a recording restarted)
    ]
    for stamp_s, subscribers, sent in steps:
        assert kind(stream.frame(tracks, stamp_s, stamp_s, subscribers)) == sent, stamp_s
    assert len(built) == sum(n > 0 for _, n, _ in steps)  # not one while unsubscribed


def _hazard(i, severity, world, size=None):
    return Hazard(
        id=i,
        label="book",
        category="book/paper",
        severity=Severity(severity),
        reason="",
        sources=("depth",),
        score=0.8,
        box_px=(0, 0, 1, 1),
        position_camera_m=(0.0, 0.0, 1.0),
        position_world_m=world,
        height_above_floor_m=0.0,
        size_m=size,
    )


def test_detection_specs_keep_world_hazards_with_their_track_ids():
    hazards = [
        _hazard(0, "high", (1.0, 0.5, 0.02), (0.3, 0.2, 0.04)),
        _hazard(1, "high", None),  # no pose: not in the world frame
        _hazard(2, "none", (2.0, 0.0, 0.0)),  # ruled out
        _hazard(3, "moderate", (0.0, 1.0, 0.1)),
    ]
    specs = detection_specs(hazards, [7, None, 8, None])
    assert [(s.id, s.class_id, s.severity) for s in specs] == [
        ("7", "book/paper", Severity.HIGH),
        ("", "book/paper", Severity.MODERATE),
    ]
    assert specs[0].center_world_m == (1.0, 0.5, 0.02) and specs[0].size_m == (0.3, 0.2, 0.04)
    assert specs[1].size_m == (0.2, 0.2, 0.2) and specs[0].score == pytest.approx(0.8)


def test_incremental_updates_equal_the_whole_grid_computation():
    """Decaying and rounding only the window with costs gives the whole grid's result."""
    steps = [
        (10.0, [CostSource(0.0, 0.0, Severity.HIGH)]),
        (10.5, [CostSource(0.0, 0.0, Severity.HIGH), CostSource(2.0, 1.0, Severity.MODERATE)]),
        (12.0, [CostSource(2.0, 1.0, Severity.MODERATE)]),
        (14.0, []),
        (40.0, []),  # everything decayed: the window is forgotten
        (41.0, [CostSource(-0.5, 0.5, Severity.CRITICAL)]),
    ]
    cm = HazardCostmap(SMALL)
    reference = np.zeros(SMALL.shape, np.float32)
    last_s = None
    for stamp_s, sources in steps:
        if last_s is not None:
            reference *= np.float32(0.5 ** ((stamp_s - last_s) / SMALL.decay_half_life_s))
        last_s = stamp_s
        np.maximum(reference, stamp_costs(SMALL, sources), out=reference)
        want = np.clip(np.rint(reference), 0, 100).astype(np.int8)
        np.testing.assert_array_equal(cm.update(sources, stamp_s), want)
    assert cm.update([], 41.0)[cm.cell_of(-0.5, 0.5)] == 100
