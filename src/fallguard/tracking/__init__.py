"""Hazards over time in the world frame: the hazard map and its SQLite event store."""

from fallguard.tracking.hazard_map import HazardMap, HazardMapConfig, UpdateResult, View, view_of
from fallguard.tracking.store import EVENT_KINDS, HazardEvent, HazardStore, TrackedHazard

__all__ = [
    "EVENT_KINDS",
    "HazardEvent",
    "HazardMap",
    "HazardMapConfig",
    "HazardStore",
    "TrackedHazard",
    "UpdateResult",
    "View",
    "view_of",
]
