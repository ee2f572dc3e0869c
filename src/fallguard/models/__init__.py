"""Learned models: COCO detectors (2D boxes) and ImageNet classifiers (crop labels)."""

from fallguard.models.types import Classification, Detection2D

__all__ = ["Classification", "Detection2D"]
