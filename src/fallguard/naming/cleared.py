"""Where the pose model found no person, across the frames of a sequence.

In a sequence the same piece of furniture or heap of things is a person-like depth
candidate frame after frame, and the pose model (6-7 ms a run) says "no person" each
time. :class:`PoseMemory` keeps those verdicts in the world frame: a depth candidate whose
position (``fallguard.person.find.candidate_position_world_m``) and size (its footprint's
length on the floor) match a remembered one is not tried again until ``recheck_frames``
frames after that pose run (the pipeline decides, ``fallguard.pipeline.run``). Only
clear verdicts are remembered: a best score under ``PersonConfig.memory_max_score``, below
the band where a body seen badly scores (models/README.md), so a person is never held back
by a doubtful verdict.
Anything new or changed in size (a person who fell where a thing was) is tried at once;
person boxes of the detector are never skipped.

The sequence runner's :class:`fallguard.naming.cache.NameCache`, the memory of the things
of a sequence, holds it (``NameCache.pose_memory``), with its matching settings
(``NamingConfig.track_*``): one rule for "the same thing as before" in a sequence.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


def sizes_match(a_m: float, b_m: float, max_change: float) -> bool:
    """Whether two sizes (m, > 0) are of the same thing: within the factor `max_change`
    of each other (the name cache's and the pose memory's rule)."""
    return max(a_m, b_m) <= max_change * min(a_m, b_m)


@dataclass
class NoPersonSeen:
    """One remembered verdict: the candidate's world position (3,) and size (m), the best
    pose score and the memory's frame counter when the pose model ran."""

    position_world_m: np.ndarray
    size_m: float
    score: float
    checked_at: int


class PoseMemory:
    """The clear pose verdicts of one sequence (module doc).

    Parameters
    ----------
    match_radius_m : a candidate within this distance of a remembered one is the same.
    max_size_change : ... and only if their sizes differ by at most this factor.
    recheck_frames : a verdict is used for this many frames after its pose run (0: never).
    """

    def __init__(self, match_radius_m: float, max_size_change: float, recheck_frames: int):
        self.match_radius_m = float(match_radius_m)
        self.max_size_change = float(max_size_change)
        self.recheck_frames = int(recheck_frames)
        self.frame = 0
        self.verdicts: list[NoPersonSeen] = []

    def start_frame(self) -> None:
        """Count a frame and forget the verdicts it may no longer use."""
        self.frame += 1
        self.verdicts = [
            v for v in self.verdicts if self.frame - v.checked_at < self.recheck_frames
        ]

    def seen_clear(self, position_world_m: np.ndarray | None, size_m: float) -> bool:
        """Whether a remembered verdict covers a candidate at ``position_world_m`` (3,)
        of ``size_m`` (a candidate without a position never is)."""
        if position_world_m is None or not np.isfinite(size_m) or size_m <= 0:
            return False
        p = np.asarray(position_world_m, dtype=np.float64)
        for v in self.verdicts:
            near = float(np.linalg.norm(p - v.position_world_m)) <= self.match_radius_m
            if near and sizes_match(size_m, v.size_m, self.max_size_change):
                return True
        return False

    def remember(self, position_world_m: np.ndarray | None, size_m: float, score: float) -> None:
        """Record a pose run of this frame that found no person (see `seen_clear`)."""
        if position_world_m is None or not np.isfinite(size_m) or size_m <= 0:
            return
        p = np.asarray(position_world_m, dtype=np.float64)
        self.verdicts.append(NoPersonSeen(p, float(size_m), float(score), self.frame))

    def to_json(self) -> dict[str, Any]:
        """The counter and verdicts, JSON-able and exact (for a resumed run)."""
        return {
            "frame": self.frame,
            "verdicts": [
                {
                    "position_world_m": v.position_world_m.tolist(),
                    "size_m": v.size_m,
                    "score": v.score,
                    "checked_at": v.checked_at,
                }
                for v in self.verdicts
            ],
        }

    def load_json(self, data: dict[str, Any]) -> None:
        """Take the state :meth:`to_json` described (nothing for ``{}``)."""
        self.frame = int(data.get("frame", 0))
        self.verdicts = [
            NoPersonSeen(
                np.asarray(d["position_world_m"], dtype=np.float64),
                float(d["size_m"]),
                float(d["score"]),
                int(d["checked_at"]),
            )
            for d in data.get("verdicts", [])
        ]
