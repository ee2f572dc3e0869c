"""Depth path: floor plane, obstacle segmentation and 3D objects."""

from fallguard.depth.types import DepthObject, FloorPlane

__all__ = ["DepthObject", "FloorPlane"]
