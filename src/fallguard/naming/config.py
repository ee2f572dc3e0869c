"""The naming stage's settings (``[naming]`` of the pipeline config file).

``top_k`` and ``max_objects`` live here only: the pipeline reads them from its
``naming`` config (``[naming] top_k``, ``[naming] max_objects``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from fallguard.config_file import keyed_by
from fallguard.vocab.categories import CATEGORIES, MIN_SIZE_M


@dataclass
class NamingConfig:
    """Parameters of depth-object naming.

    Attributes
    ----------
    crop_scale : float
        Crop side over box side (3.0: the paper's region three times the object).
    square_crop : bool
        Expand the region to a square before clamping.
    top_k : int
        Labels kept per object.
    max_objects : int
        At most this many objects are classified per frame (nearest first); the rest
        stay unnamed (category ``other``) with a note.
    min_crop_px : int
        A crop side never smaller than this (tiny far objects).
    min_size_m : dict of category to metres
        A category is not chosen for an object whose largest measured extent is smaller.
        The one table of minimum physical sizes; the rules reuse it (see
        ``fallguard.rules.judge``, "not supported by depth"). A file's
        ``[naming.min_size_m]`` entries replace those of the same categories.
    size_min_fraction, size_max_factor : float
        A label fits the measured size (largest extent) when it is at least
        ``size_min_fraction`` times its class's smallest plausible size and at most
        ``size_max_factor`` times its largest (``size_m`` of ``data/ontology.json``,
        :func:`fallguard.vocab.ontology.size_range_of`); the slack covers a part hidden
        or cut off, and the depth noise that widens a small segment. A label that does
        not fit is not chosen (a 25 cm "toilet", a 40 cm "cup"); the next that fits is,
        or none. The same test drops a detector label in fusion.
    min_category_probability : float
        Below this summed probability of the best category the object stays unnamed (see
        the module doc). Measured (``fallguard eval hazards --scenes 20 --paper``, naming
        sweep over the 83 matched depth-only hazards): 0.5 keeps 12 names, 4 of the right
        category, against 15 of 83 at 0, and the severity right for 78 (77 at 0); below
        0.5 a wrong "animal" at 0.46 stays. On the real frames (TUM office, pcl_floor) all
        names under 0.5 were wrong: castors as "safety pin" / "hair slide" (0.2), a chrome
        stand as "turnstile" (0.3) or "file" cabinet (0.38), a box as "laptop" (0.34-0.48).
        An unknown object is judged a thing on the floor (``high``): the cautious side.
    track_match_radius_m : float
        In sequences (:class:`fallguard.naming.cache.NameCache`): largest world distance
        between a depth object's centroid and a named thing whose labels it may reuse.
    track_max_size_change : float
        A thing is classified again when its largest extent differs by more than this
        factor from every size it was named at (``track_sizes_kept``).
    track_sizes_kept : int
        The sizes of a thing's last classifications with the same name that a reuse may
        match (a piece whose measured size flips between views, such as a cord seen
        whole or in part, is then not classified in every frame); 1: only the last.
    track_confirm_frames : int
        A thing's labels are reused only after this many consecutive classifications
        chose the same name for it.
    track_recheck_frames : int
        A reused name is re-checked by the classifier after this many frames; 0 turns
        reuse off (every frame classifies, as for single frames).
    track_forget_frames : int
        A thing not seen for this many frames is forgotten.
    """

    __config_numbers_at_least__ = 0.0  # fallguard.config_file.NUMBERS_AT_LEAST

    crop_scale: float = 3.0
    square_crop: bool = True
    top_k: int = 5
    max_objects: int = 5
    min_crop_px: int = 32
    min_size_m: dict[str, float] = field(
        default_factory=lambda: dict(MIN_SIZE_M), metadata=keyed_by("category", CATEGORIES)
    )
    size_min_fraction: float = 0.7
    size_max_factor: float = 1.25
    min_category_probability: float = 0.5
    track_match_radius_m: float = 0.25
    track_max_size_change: float = 1.5
    track_sizes_kept: int = 4
    track_confirm_frames: int = 2
    track_recheck_frames: int = 30
    track_forget_frames: int = 30
