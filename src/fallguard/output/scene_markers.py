"""What the ROS nodes draw and report per tracked hazard, without ROS types.

:func:`marker_specs` gives the RViz markers (a sphere and a text label per live track,
coloured by severity, faint while tentative) and :func:`detection_specs` the content of
a ``vision_msgs/Detection3D`` per detected hazard (class, score, world box, track id). A
node copies these plain values into its ROS messages, so the ROS 1 and ROS 2 nodes draw
the same thing. :class:`MarkerStream` is what both nodes publish on their marker topic:
the markers that changed, and now and then the whole state (:func:`marker_array`,
:func:`marker_changes`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from fallguard.vocab.hazard import Hazard, Severity

#: RViz colours (r, g, b) per severity.
SEVERITY_RGB: dict[Severity, tuple[float, float, float]] = {
    Severity.NONE: (0.6, 0.6, 0.6),
    Severity.MODERATE: (1.0, 0.8, 0.0),
    Severity.HIGH: (1.0, 0.35, 0.0),
    Severity.CRITICAL: (0.9, 0.0, 0.1),
}
#: Opacity of confirmed and of tentative (not yet confirmed) hazards.
CONFIRMED_ALPHA, TENTATIVE_ALPHA = 0.9, 0.35


@dataclass(frozen=True)
class MarkerStyle:
    """Sizes of the drawn markers."""

    sphere_diameter_m: float = 0.25
    #: The label floats this far above the hazard.
    text_offset_m: float = 0.35
    text_height_m: float = 0.15
    #: Box size of a hazard whose extent was not measured (a 2D-only detection).
    default_size_m: tuple[float, float, float] = (0.2, 0.2, 0.2)


class Track(Protocol):
    """What a marker needs of a tracked hazard (``fallguard.tracking.TrackedHazard``)."""

    track_id: int
    label: str
    severity: Severity
    position_world: tuple[float, float, float]
    confirmed: bool


@dataclass(frozen=True)
class MarkerSpec:
    """One RViz marker: ``kind`` is ``"sphere"`` or ``"text"``; position in the world frame."""

    ns: str
    id: int
    kind: str
    position_world_m: tuple[float, float, float]
    scale_m: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    text: str = ""


def marker_specs(tracks: Sequence[Track], style: MarkerStyle | None = None) -> list[MarkerSpec]:
    """A sphere (ns ``fallguard/body``) and a label (``fallguard/label``) per track, id = track id.

    The label reads ``#id label (severity)``, with ``?`` while the track is tentative.
    """
    style = style or MarkerStyle()
    out: list[MarkerSpec] = []
    d = style.sphere_diameter_m
    for t in tracks:
        rgba = (*SEVERITY_RGB[t.severity], CONFIRMED_ALPHA if t.confirmed else TENTATIVE_ALPHA)
        x, y, z = (float(v) for v in t.position_world)
        out.append(MarkerSpec("fallguard/body", t.track_id, "sphere", (x, y, z), (d, d, d), rgba))
        state = "" if t.confirmed else "?"
        out.append(
            MarkerSpec(
                "fallguard/label",
                t.track_id,
                "text",
                (x, y, z + style.text_offset_m),
                (0.0, 0.0, style.text_height_m),
                rgba,
                f"#{t.track_id} {t.label} ({t.severity.value}){state}",
            )
        )
    return out


@dataclass(frozen=True)
class DetectionSpec:
    """The content of one ``vision_msgs/Detection3D``: world-frame box, class, track id."""

    id: str
    class_id: str
    score: float
    center_world_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    severity: Severity


def detection_specs(
    hazards: Sequence[Hazard],
    track_ids: Sequence[int | None],
    style: MarkerStyle | None = None,
) -> list[DetectionSpec]:
    """A detection per hazard with a world position (``track_ids[i]`` is hazard i's track).

    ``class_id`` is the hazard category (e.g. ``book/paper``), ``id`` the track id as a
    string (empty when the hazard was not tracked), the box size the hazard's measured
    extent or ``style.default_size_m``. Ruled-out objects (severity ``none``) are left out.
    """
    style = style or MarkerStyle()
    out = []
    for h, tid in zip(hazards, track_ids, strict=True):
        if h.position_world_m is None or not h.is_hazard:
            continue
        size = h.size_m if h.size_m is not None else style.default_size_m
        p = h.position_world_m
        out.append(
            DetectionSpec(
                id="" if tid is None else str(tid),
                class_id=h.category,
                score=float(h.score),
                center_world_m=(float(p[0]), float(p[1]), float(p[2])),
                size_m=(float(size[0]), float(size[1]), float(size[2])),
                severity=h.severity,
            )
        )
    return out


@dataclass(frozen=True)
class MarkerMsgTypes:
    """The message classes of one ROS version (rospy's genpy or rclpy's) a MarkerArray needs.

    Both versions' classes take keyword arguments and share the Marker constants, so one
    function fills either (:func:`marker_array`).
    """

    header: Any
    marker: Any
    marker_array: Any


@dataclass
class MarkerCache:
    """The Marker messages sent by the last :func:`marker_array` or :func:`marker_changes`
    calls, kept by a node.

    Building a message costs more than setting its fields, and setting a field costs more
    than comparing it: a cached Marker is refilled only where its spec changed.
    """

    #: The DELETEALL that opens every whole array.
    delete_all: Any = None
    #: (ns, id) -> (the spec last sent, its Marker).
    markers: dict[tuple[str, int], tuple[MarkerSpec, Any]] = field(default_factory=dict)


def _fill(m: Any, s: MarkerSpec, kinds: dict[str, int], last: MarkerSpec | None) -> None:
    """Write spec ``s`` into Marker ``m``: every field when ``last`` is None, else only
    those in which ``s`` differs from ``last`` (what ``m`` holds)."""
    if last is None or s.kind != last.kind:
        m.type = kinds[s.kind]
    if last is None or s.text != last.text:
        m.text = s.text
    if last is None or s.position_world_m != last.position_world_m:
        p = m.pose.position
        p.x, p.y, p.z = s.position_world_m
    if last is None or s.scale_m != last.scale_m:
        v = m.scale
        v.x, v.y, v.z = s.scale_m
    if last is None or s.rgba != last.rgba:
        c = m.color
        c.r, c.g, c.b, c.a = s.rgba


def _new_marker(Marker: Any, s: MarkerSpec) -> Any:
    """An ADD Marker of ``s``'s (ns, id), not yet filled.

    Frame-locked: RViz transforms it into its fixed frame again on every update, so a
    marker that is not sent again stays at its place in the world frame when the fixed
    frame moves against it (``odom`` while localization corrects ``map``).
    """
    m = Marker(ns=s.ns, id=s.id, action=Marker.ADD, frame_locked=True)
    m.pose.orientation.w = 1.0
    return m


def _kinds(Marker: Any) -> dict[str, int]:
    return {"sphere": Marker.SPHERE, "text": Marker.TEXT_VIEW_FACING}


def marker_array(
    specs: Sequence[MarkerSpec],
    stamp: Any,
    frame_id: str,
    msg: MarkerMsgTypes,
    cache: MarkerCache | None = None,
) -> Any:
    """A ``visualization_msgs/MarkerArray``: DELETEALL, then the specs as spheres and labels.

    ``stamp`` is the ROS version's time (``rospy.Time`` or ``builtin_interfaces/Time``);
    every marker is in ``frame_id``. With a ``cache`` kept by the caller between calls,
    the messages of the previous call are reused (the DELETEALL, and the Marker of an
    (ns, id) seen then, refilled where its spec changed); the cache then holds this call's.
    The returned array shares those messages: publish it before the next call.
    """
    Marker = msg.marker
    kinds = _kinds(Marker)
    header = msg.header(stamp=stamp, frame_id=frame_id)
    cache = cache if cache is not None else MarkerCache()
    if cache.delete_all is None:
        cache.delete_all = Marker(action=Marker.DELETEALL)
    cache.delete_all.header = header
    out = msg.marker_array()
    markers = out.markers
    markers.append(cache.delete_all)
    previous, cache.markers = cache.markers, {}
    for s in specs:
        key = (s.ns, s.id)
        last, m = previous.get(key, (None, None))
        if m is None:
            m = _new_marker(Marker, s)
        _fill(m, s, kinds, last)
        m.header = header
        markers.append(m)
        cache.markers[key] = (s, m)
    return out


def _changed(s: MarkerSpec, last: MarkerSpec, min_move_m: float) -> bool:
    """Whether ``s`` draws other than ``last``: moved by more than ``min_move_m``, or any
    other field differs."""
    if s == last:
        return False
    return (
        s.kind != last.kind
        or s.text != last.text
        or s.rgba != last.rgba
        or s.scale_m != last.scale_m
        or math.dist(s.position_world_m, last.position_world_m) > min_move_m
    )


def marker_changes(
    specs: Sequence[MarkerSpec],
    stamp: Any,
    frame_id: str,
    msg: MarkerMsgTypes,
    cache: MarkerCache,
    min_move_m: float,
) -> Any | None:
    """A MarkerArray that turns the markers the ``cache`` holds (those sent) into ``specs``.

    A DELETE per cached (ns, id) that ``specs`` lacks, then an ADD per spec that is new or
    changed: moved more than ``min_move_m`` from where it was sent, or else different at
    all; an unchanged marker is not sent again (RViz keeps a marker until it is deleted).
    None when nothing changed. The cache then holds what a subscriber that applied every
    array has: for an unchanged spec, the one sent before (so a slow drift is sent once it
    adds up to ``min_move_m``). The changed Markers are the cache's messages, refilled:
    publish the array before the next call.
    """
    Marker = msg.marker
    previous = cache.markers
    current: dict[tuple[str, int], tuple[MarkerSpec, Any]] = {}
    changed = []
    for s in specs:
        key = (s.ns, s.id)
        entry = previous.get(key)
        if entry is not None and not _changed(s, entry[0], min_move_m):
            current[key] = entry
            continue
        if entry is None:
            m, last = _new_marker(Marker, s), None
        else:
            last, m = entry
        _fill(m, s, _kinds(Marker), last)
        current[key] = (s, m)
        changed.append(m)
    cache.markers = current
    gone = [key for key in previous if key not in current]
    if not changed and not gone:
        return None
    header = msg.header(stamp=stamp, frame_id=frame_id)
    out = msg.marker_array()
    markers = out.markers
    for ns, marker_id in gone:
        markers.append(Marker(header=header, ns=ns, id=marker_id, action=Marker.DELETE))
    for m in changed:
        m.header = header
        markers.append(m)
    return out


#: Queue (ROS 1) or history depth (ROS 2) of a node's marker topic: each array of a
#: :class:`MarkerStream` holds changes, so losing one from a full queue matters.
MARKER_QUEUE_DEPTH = 10


class MarkerStream:
    """The messages of a node's marker topic: each frame's changes, the whole state when due.

    A processed frame's array (:meth:`frame`) holds only the markers that changed since
    those sent (:func:`marker_changes`: new, moved by more than ``min_move_m``, restyled,
    deleted), nothing when none did; it holds the whole state (DELETEALL, then every
    marker: :func:`marker_array`) on the first frame, when the number of subscribers rose
    (a newcomer has no markers yet) and ``full_period_s`` of image time after the last
    whole one, so that a subscriber that lost an array (best effort, or a full queue) is
    whole again then. While nothing subscribes, nothing is built. A subscriber that
    applies every array in order holds each track's markers within ``min_move_m`` of its
    position. :meth:`whole` is the current state for a subscriber that just connected.

    Not thread-safe: the node calls it under the lock under which it updates the tracks.
    """

    def __init__(
        self,
        types: MarkerMsgTypes,
        frame_id: str,
        *,
        full_period_s: float,
        min_move_m: float,
        style: MarkerStyle | None = None,
    ) -> None:
        self.types, self.frame_id = types, frame_id
        self.full_period_s, self.min_move_m = full_period_s, min_move_m
        self.style = style or MarkerStyle()
        self.cache = MarkerCache()
        self._subscribers = 0
        self._last_whole_s: float | None = None

    def frame(
        self, tracks: Sequence[Track], stamp: Any, stamp_s: float, subscribers: int
    ) -> Any | None:
        """The MarkerArray to publish for a frame of image time ``stamp_s`` (``stamp``: its
        ROS time) with these live ``tracks``, or None: no ``subscribers`` now (nothing is
        built), or no marker changed."""
        rose = subscribers > self._subscribers
        self._subscribers = subscribers
        if subscribers <= 0:
            return None
        specs = marker_specs(tracks, self.style)
        last = self._last_whole_s
        if rose or last is None or abs(stamp_s - last) >= self.full_period_s:
            self._last_whole_s = stamp_s
            return marker_array(specs, stamp, self.frame_id, self.types, self.cache)
        return marker_changes(specs, stamp, self.frame_id, self.types, self.cache, self.min_move_m)

    def whole(self, tracks: Sequence[Track], stamp: Any) -> Any:
        """DELETEALL, then every marker of ``tracks``, in new messages (the arrays of
        :meth:`frame` go on from the state sent before: this one is within ``min_move_m``
        of it)."""
        return marker_array(marker_specs(tracks, self.style), stamp, self.frame_id, self.types)
