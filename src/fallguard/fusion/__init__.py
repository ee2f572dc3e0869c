"""Fusion of the RGB and depth paths into physical objects."""
