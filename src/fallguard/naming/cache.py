"""Names of things across the frames of a sequence: each thing classified once, not per frame.

A sequence runner (``fallguard run``, the ROS nodes) keeps one :class:`NameCache` and passes
it to every ``Pipeline.process(frame, names=cache)``. The cache holds the things it has
named, in the world frame: position (mean of the depth object's centroid), largest extent
and the classifier's top-k labels. Per frame:

1. :meth:`NameCache.assign` matches the depth objects that need a name to the things,
   one to one, closest first, within ``NamingConfig.track_match_radius_m``.
2. A matched object reuses the thing's labels (no classifier run) when the thing is
   confirmed (its last ``track_confirm_frames`` classifications chose the same name, an
   unsure one included: a thing the classifier names differently from view to view is
   classified in every frame, as without the cache), its size is within the factor
   ``track_max_size_change`` of a size at which it was classified with that name (one of
   the last ``track_sizes_kept``: a thing seen whole after being half hidden, or two
   things merged, is classified again; one whose measured size flips between views it
   was named in at both, such as a cord seen whole or in part, is not), and it was
   classified less than ``track_recheck_frames`` frames ago (a slow re-check).
   Otherwise it is classified.
3. :meth:`NameCache.update` records this frame's labels and positions; things not seen for
   ``track_forget_frames`` frames are forgotten.

The cache also holds the sequence's :class:`fallguard.naming.cleared.PoseMemory`
(``pose_memory``, matched with the same ``track_*`` settings): the person-like depth
candidates in which the pose model clearly found no person.

Without a camera pose nothing is matched (camera coordinates change as the robot moves).
The name itself is chosen from the labels as for a fresh classification
(:func:`fallguard.naming.name.choose_name`, with the object's current size).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fallguard.depth.types import DepthObject
from fallguard.models.types import Classification
from fallguard.naming.cleared import PoseMemory, sizes_match
from fallguard.naming.config import NamingConfig
from fallguard.naming.name import choose_name
from fallguard.vocab.categories import UNNAMED


@dataclass
class NamedThing:
    """One thing the cache has named.

    Attributes
    ----------
    thing_id : int
        Stable within the cache (1, 2, ...).
    position_world_m : (3,) float64
        Mean world position of its depth objects' centroids, metres.
    size_m : float
        Largest extent when it was last classified, metres.
    sizes_m : list of float
        Largest extents (metres) of its last classifications that chose ``name`` (at most
        ``NamingConfig.track_sizes_kept``; the latest last): the sizes it was named at.
    labels : list of Classification
        The classifier's top-k of its last classification.
    classified_frames : int
        Consecutive classifications, up to the last, that chose the same name.
    name : str
        The name its last classification chose (``"unknown object"`` when unsure).
    classified_at : int
        The cache's frame counter at its last classification.
    last_seen : int
        The cache's frame counter when it was last matched.
    """

    thing_id: int
    position_world_m: np.ndarray
    size_m: float
    labels: list[Classification]
    classified_frames: int = 1
    name: str = ""
    classified_at: int = 0
    last_seen: int = 0
    sizes_m: list[float] = field(default_factory=list)
    _positions: list[np.ndarray] = field(default_factory=list, repr=False)


@dataclass
class Assignment:
    """What the cache says about one depth object: its thing (None: new) and whether the
    thing's labels are reused (True) or the object must be classified (False)."""

    thing: NamedThing | None
    reuse: bool


def _world_centroid(obj: DepthObject, T_world_camera: np.ndarray) -> np.ndarray:
    c = np.asarray(obj.centroid_camera_m, dtype=np.float64)
    p: np.ndarray = T_world_camera[:3, :3] @ c + T_world_camera[:3, 3]
    return p


def _size_m(obj: DepthObject) -> float | None:
    extent = np.asarray(obj.extent_m, dtype=np.float64)
    return float(np.nanmax(extent)) if np.isfinite(extent).any() else None


class NameCache:
    """The named things of one sequence (see the module doc).

    Parameters
    ----------
    config : NamingConfig
        Its ``track_*`` fields; default the defaults.
    """

    #: Centroid positions averaged per thing (a moving mean: the robot's pose drifts).
    POSITION_WINDOW = 10

    def __init__(self, config: NamingConfig | None = None) -> None:
        self.config = cfg = config or NamingConfig()
        self.things: dict[int, NamedThing] = {}
        self.frame = 0
        self._next_id = 1
        self.pose_memory = PoseMemory(
            cfg.track_match_radius_m, cfg.track_max_size_change, cfg.track_recheck_frames
        )

    def to_json(self) -> dict[str, Any]:
        """The cache's things and counters, JSON-able and exact (a resumed ``fallguard run``
        names as an uninterrupted one would)."""
        return {
            "frame": self.frame,
            "next_id": self._next_id,
            "pose_memory": self.pose_memory.to_json(),
            "things": [
                {
                    "thing_id": t.thing_id,
                    "size_m": float(t.size_m),
                    "sizes_m": [float(v) for v in t.sizes_m],
                    "labels": [dataclasses.asdict(c) for c in t.labels],
                    "classified_frames": t.classified_frames,
                    "name": t.name,
                    "classified_at": t.classified_at,
                    "last_seen": t.last_seen,
                    "positions": [np.asarray(p, np.float64).tolist() for p in t._positions],
                }
                for t in self.things.values()
            ],
        }

    @classmethod
    def from_json(cls, config: NamingConfig | None, data: dict[str, Any]) -> NameCache:
        """The cache :meth:`to_json` described (an empty one for ``{}``)."""
        out = cls(config)
        out.frame = int(data.get("frame", 0))
        out._next_id = int(data.get("next_id", 1))
        out.pose_memory.load_json(data.get("pose_memory", {}))
        for d in data.get("things", []):
            positions = [np.asarray(p, np.float64) for p in d["positions"]]
            thing = NamedThing(
                int(d["thing_id"]),
                np.mean(positions, axis=0) if positions else np.zeros(3),
                float(d["size_m"]),
                [Classification(**c) for c in d["labels"]],
                classified_frames=int(d["classified_frames"]),
                name=str(d["name"]),
                classified_at=int(d["classified_at"]),
                last_seen=int(d["last_seen"]),
                sizes_m=[float(v) for v in d.get("sizes_m", [d["size_m"]])],
                _positions=positions,
            )
            out.things[thing.thing_id] = thing
        return out

    def _name(self, labels: Sequence[Classification], size_m: float) -> str:
        """The name naming chooses from `labels` for a thing of `size_m`."""
        label, _, score = choose_name(labels, size_m, self.config.min_size_m)
        return label if score >= self.config.min_category_probability else UNNAMED

    def assign(
        self, objects: Sequence[DepthObject], T_world_camera: np.ndarray | None
    ) -> list[Assignment]:
        """Start a frame: one Assignment per object, in order (module doc, steps 1-2)."""
        self.frame += 1
        cfg = self.config
        out = [Assignment(None, False) for _ in objects]
        if T_world_camera is None or not self.things:
            return out
        T = np.asarray(T_world_camera, dtype=np.float64)
        pairs = []
        for i, obj in enumerate(objects):
            p = _world_centroid(obj, T)
            for tid, thing in self.things.items():
                d = float(np.linalg.norm(p - thing.position_world_m))
                if d <= cfg.track_match_radius_m:
                    pairs.append((d, i, tid))
        used: set[int] = set()
        for _, i, tid in sorted(pairs):
            if out[i].thing is not None or tid in used:
                continue
            used.add(tid)
            thing = self.things[tid]
            size = _size_m(objects[i])
            same_size = size is not None and any(
                sizes_match(size, seen, cfg.track_max_size_change) for seen in thing.sizes_m
            )
            fresh = self.frame - thing.classified_at < cfg.track_recheck_frames
            confirmed = thing.classified_frames >= cfg.track_confirm_frames
            out[i] = Assignment(thing, bool(same_size and fresh and confirmed))
        return out

    def update(
        self,
        objects: Sequence[DepthObject],
        assignments: Sequence[Assignment],
        labels: Sequence[list[Classification] | None],
        T_world_camera: np.ndarray | None,
    ) -> None:
        """End a frame: record each object's labels (None: not classified in this frame)
        and position; forget things not seen for ``track_forget_frames`` frames."""
        if T_world_camera is not None:
            T = np.asarray(T_world_camera, dtype=np.float64)
            for obj, a, lab in zip(objects, assignments, labels, strict=True):
                size = _size_m(obj)
                if a.thing is None and (not lab or size is None):
                    continue
                thing = a.thing
                if thing is None:
                    assert size is not None  # (checked above)
                    thing = NamedThing(self._next_id, np.zeros(3), size, [], classified_frames=0)
                    self.things[thing.thing_id] = thing
                    self._next_id += 1
                if lab and size is not None:
                    name = self._name(lab, size)
                    same_name = name == thing.name
                    thing.classified_frames = thing.classified_frames + 1 if same_name else 1
                    kept = thing.sizes_m if same_name else []
                    thing.sizes_m = [*kept, size][-max(1, self.config.track_sizes_kept) :]
                    thing.name = name
                    thing.labels = list(lab)
                    thing.size_m = size
                    thing.classified_at = self.frame
                thing._positions = [*thing._positions, _world_centroid(obj, T)][
                    -self.POSITION_WINDOW :
                ]
                thing.position_world_m = np.mean(thing._positions, axis=0)
                thing.last_seen = self.frame
        stale = [
            k
            for k, t in self.things.items()
            if self.frame - t.last_seen >= self.config.track_forget_frames
        ]
        for k in stale:
            del self.things[k]
