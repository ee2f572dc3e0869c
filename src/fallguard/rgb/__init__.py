"""RGB path: 3D localization of detector boxes."""
