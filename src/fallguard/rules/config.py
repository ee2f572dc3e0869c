"""The hazard rules' parameters: the defaults of the paper, and a user rule file.

The defaults are the field defaults of the section dataclasses below, after the paper
"Active fall prevention: robotic vision in AAL" (section "Hazard classification"), each
documented where it is declared. They are the only copy: no bundled file repeats them.
The code needs typed defaults anyway (``RulesConfig()`` works without reading a file, in
tests and in the library), and a second copy in a data file would have to be kept equal
to them by hand; the field types also tell the one parser
(:func:`fallguard.config_file.dataclass_from_table`) what each key of a user file takes.

A user rule file (``--rules FILE`` or ``PipelineConfig.rules_file``) sets any of these,
one table per section::

    [range]
    max_reliable_distance_m = 4.5

    [height]
    max_bottom_height_m = 0.2

    [severity]
    default = "moderate"

    [severity.by_category]
    animal = "high"          # the other categories keep their default

It may also state ``schema = "fallguard.rules"`` and ``version = 1``. An unknown section,
key, category or severity, or a value of the wrong type, is a one-line InputError.

The rules run in this order on every fused object; the first that decides gives the
verdict and its reason (every object, kept or ruled out, carries one):

1. person: a person lying on the floor is a fall that has already happened (severity
   ``[severity] person_lying``); any other person is not a trip hazard.
2. range: an object farther from the camera than depth can see a thing of
   ``[range] detectable_height_m`` (from the noise measured on the floor of the frame) is
   beyond the sensor's reliable range: ruled out (its heights and size are noise).
   Without a floor (noise unknown) the cut is ``[range] max_reliable_distance_m``.
3. depth support: a detection of a category that only holds big things (furniture;
   people are judged by rule 1) whose depth (its RGB-path depth segment and the depth
   pieces merged with it) reaches less than that category's minimum size above the floor
   is "not supported by depth": ruled out (a false "diningtable" box over a carpet). The
   minimum sizes are the naming stage's table (pipeline config ``[naming] min_size_m``:
   furniture 0.3 m, person 0.4 m), one table for both. A detection without depth in its
   box (floor ray) or without a floor is not checked.
4. height: an object whose bottom is higher than ``[height] max_bottom_height_m`` above
   the floor stands on a table or shelf: ruled out. The bottom is the lowest of the
   object's depth pieces, its RGB depth segment and the depth at its box's bottom-centre
   region (where it touches what it stands on: a chair seen by its seat whose box bottom
   meets the floor stands on the floor). Furniture stands on the floor by definition
   unless that bottom-centre depth says otherwise. When the plane in view is known not
   to be the floor (a table: the camera-height prior or the pose puts the floor
   elsewhere) and no floor is seen, an object whose height above the floor is unknown is
   not on the floor: ruled out. An object whose bottom a nearer surface hides (its depth
   pieces all have ``bottom_occluded``: a bin behind a desk's edge and a chair) is not
   ruled out by its lowest visible point up to ``[height] occluded_max_bottom_height_m``:
   what holds it up is at most that high, lower than any table or shelf it could stand
   on, so it stands on the floor as far as depth can tell.
5. map, fixed parts: an object whose floor footprint lies on occupied cells of the
   semantic map (at least ``[map] fixed_part_min_occupied_fraction`` of it) is a wall or
   a big piece of furniture already in the map: ruled out.
6. structure, without a map (or pose): the vertical surfaces found in the depth
   (:mod:`fallguard.depth.walls`) stand in for the map's walls. A depth object of the
   categories ``[walls] categories`` whose points lie on such a surface (at least
   ``part_of_wall_min_fraction`` of them within ``on_wall_k_sigma`` times the surface's
   own residual, at least ``on_wall_min_m``) is "part of a wall" when it is unnamed
   (category ``other``); one that reaches at least ``by_wall_min_top_m`` above the floor,
   comes within ``by_wall_max_distance_m`` of a surface, and which the surface outreaches
   by ``by_wall_min_overhang_m`` along it (the surface is not the object's own face, a
   chair's back) is "furniture by the wall"; both are ruled out. Whatever the map, a
   depth object at least ``tall_min_height_m`` tall whose footprint is at most
   ``thin_max_width_m`` long is a tall thin structure (a door jamb, a post, a standing
   person's legs), not a trip hazard: ruled out; so are two thin uprights side by side
   that run off the image's top edge (``legs_min_upright``: a standing person's legs).
7. furniture: furniture within ``[map] furniture_wall_distance_m`` of an occupied cell
   stands by a wall and is normal (ruled out); further away it is in the middle of the
   room: severity ``[severity] furniture_mid_room``. Without a map the wall test cannot
   be made: severity ``[severity] furniture_no_map``, and a warning says so.
8. category: severity ``[severity.by_category]`` for the object's ontology category,
   else ``[severity] default`` ("other things on the floor"). A thing whose height above
   the floor is unknown (depth in view but no floor plane, nor a pose or camera height
   that places the floor) may stand on a table as well as on the floor: its severity is
   at most ``[severity] height_unknown`` (moderate: the robot is told, not stopped, for
   what the rules could not place).

Severities: "none" (ruled out), "moderate" (finish the task, tell the user later),
"high" (stop and warn now), "critical" (a fall has happened).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Generic, Literal, TypeVar, overload

from fallguard.config_file import dataclass_from_table, keyed_by, read_toml
from fallguard.vocab.categories import CATEGORIES
from fallguard.vocab.hazard import Severity


@dataclass(frozen=True)
class RangeRules:
    """``[range]``: how far the depth sensor is trusted.

    Attributes
    ----------
    detectable_height_m : float
        Objects are ruled out beyond the depth at which the minimum detectable height
        (:meth:`fallguard.depth.types.FloorNoise.min_detectable_height_m`, from the noise
        measured on the frame's floor) exceeds this: there a bump in the floor, a wall's
        foot or a table's leg look alike. 5 cm is a shoe or a toy; with the Kinect model
        and a camera 1 m above the floor it is reached at about 4.5 m.
    max_reliable_distance_m : float
        The cut (distance of the object's position from the camera) when no floor noise is
        known (no floor in view). A Kinect-class sensor's depth noise is about 1 cm at 2 m
        and 3 cm at 4-4.5 m.
    """

    __config_numbers_at_least__ = 0.0  # fallguard.config_file.NUMBERS_AT_LEAST

    detectable_height_m: float = 0.05
    max_reliable_distance_m: float = 4.0


@dataclass(frozen=True)
class HeightRules:
    """``[height]``: what stands on the floor.

    Attributes
    ----------
    max_bottom_height_m : float
        An object whose bottom is higher than this above the floor is on a table or shelf.
    occluded_max_bottom_height_m : float
        An object whose bottom is hidden by a nearer surface stands on something no higher
        than its lowest visible point; up to this height that is lower than the tables
        and shelves things are put on (coffee tables, TV benches and stools are 0.35 m
        and higher), so it is on the floor.
    """

    __config_numbers_at_least__ = 0.0  # fallguard.config_file.NUMBERS_AT_LEAST

    max_bottom_height_m: float = 0.15
    occluded_max_bottom_height_m: float = 0.3


@dataclass(frozen=True)
class MapRules:
    """``[map]``: the semantic map tests.

    Attributes
    ----------
    fixed_part_min_occupied_fraction : float
        Share of the footprint on occupied cells from which an object is a fixed part of
        the home.
    map_tolerance_m : float
        The footprint of a depth object is its own points seen from above; a point counts
        as on an occupied cell within this distance of one (pose and map errors). Objects
        seen only by the RGB path use a square of their size about their position.
    furniture_wall_distance_m : float
        Furniture at most this far from the nearest occupied cell stands by a wall.
    min_footprint_m : float
        Footprint side used when an object's size is unknown, and the smallest one.
    """

    __config_numbers_at_least__ = 0.0  # fallguard.config_file.NUMBERS_AT_LEAST

    fixed_part_min_occupied_fraction: float = 0.5
    map_tolerance_m: float = 0.1
    furniture_wall_distance_m: float = 0.5
    min_footprint_m: float = 0.05


@dataclass(frozen=True)
class WallRules:
    """``[walls]``: structure found in the depth, used when there is no map.

    Attributes
    ----------
    categories : tuple of str
        Categories the wall rules apply to: unnamed things (a named shoe or a cat by a
        wall stays a hazard; a detected chair against a desk keeps the furniture rule:
        on the TUM office frame the desk fronts found are where the chairs stand).
    part_of_wall_min_fraction : float
        Share of an object's points on a surface from which it is part of the wall.
    on_wall_k_sigma, on_wall_min_m : float
        A point is on a surface within ``k`` times the surface's residual spread, and at
        least ``on_wall_min_m`` (a skirting board, a cabinet's handles).
    by_wall_max_distance_m : float
        An object whose nearest point is this close to a surface stands against it.
    by_wall_min_top_m : float
        ... and it is furniture by the wall when it reaches this high (a low thing
        against a wall is still a trip hazard).
    span_margin_m : float
        The object must be within the surface's extent along it, widened by this.
    by_wall_min_overhang_m : float
        For "furniture by the wall" the surface reaches at least this far beyond the
        object along it, on one side (else it is the object's own face).
    tall_min_height_m, thin_max_width_m : float
        A tall thin structure: at least this tall, footprint at most this long.
    legs_min_upright, legs_max_apart_m : float
        A standing person's legs seen without the body: two depth-only objects, each at
        least ``legs_min_upright`` times taller than its footprint is wide and at most
        ``thin_max_width_m`` wide, their centroids at most ``legs_max_apart_m`` apart (a
        standing adult's feet: 0.1 to 0.5 m), at least one of them cut by the image's top
        edge (``[person] lying_top_edge_px``: it goes on above the view, and a robot's low
        camera sees a standing person only to the knees 2.5 m ahead). Both are ruled out.
        Simulated legs 2.5-3 m ahead: 2.2 to 4.5 times taller than wide.
    """

    __config_numbers_at_least__ = 0.0  # fallguard.config_file.NUMBERS_AT_LEAST

    categories: tuple[str, ...] = ("other",)
    part_of_wall_min_fraction: float = 0.5
    on_wall_k_sigma: float = 3.0
    on_wall_min_m: float = 0.03
    by_wall_max_distance_m: float = 0.15
    by_wall_min_top_m: float = 0.3
    span_margin_m: float = 0.1
    by_wall_min_overhang_m: float = 0.3
    tall_min_height_m: float = 1.0
    thin_max_width_m: float = 0.3
    legs_min_upright: float = 2.0
    legs_max_apart_m: float = 0.5


@dataclass(frozen=True)
class PersonRules:
    """``[person]``: when a person is lying on the floor.

    Attributes
    ----------
    lying_max_top_height_m : float
        Lying: the top of the person is at most this high above the floor ...
    lying_min_box_aspect : float
        ... or, when the top is unknown or cut by the image edge, the box is at least
        this much wider than tall (width / height) ...
    lying_max_bottom_height_m : float
        ... and in both cases the person's bottom is on the floor (at most this high).
        With the box test alone and no known bottom, the person is only possibly lying
        (``[severity] person_maybe_lying``).
    lying_top_edge_px : float
        A box whose top is at most this many pixels below the image's top edge is cut by
        it (the top measured is where the view ends): the detector's boxes of a person
        whose head is out of view end a few pixels inside the image (NanoDet on the
        simulated person standing 1.5 m ahead: 3.7 px). The depth-support rule does not
        refute a person whose box is cut so: its depth's top is where the view ends.
    """

    __config_numbers_at_least__ = 0.0  # fallguard.config_file.NUMBERS_AT_LEAST

    lying_max_top_height_m: float = 0.6
    lying_min_box_aspect: float = 1.3
    lying_max_bottom_height_m: float = 0.3
    lying_top_edge_px: float = 8.0


@dataclass(frozen=True)
class SeverityRules:
    """``[severity]`` and ``[severity.by_category]``: the verdicts.

    Attributes
    ----------
    person_lying : Severity
        A person lying on the floor.
    person_maybe_lying : Severity
        A wide person box with no height above the floor known (no floor, no depth):
        maybe down.
    furniture_mid_room : Severity
        Furniture away from the walls of the map.
    furniture_no_map : Severity
        Furniture when there is no map to tell where the walls are.
    default : Severity
        Other things on the floor.
    height_unknown : Severity
        The most a thing of unknown height above the floor can be (no floor plane, pose
        or camera height: it may be on a table). On the TUM office frame with four times
        a stereo camera's noise added, where no floor plane is found, 9 things on the
        desk would otherwise be ``high``.
    by_category : dict of category to Severity
        Severity of things on the floor of these ontology categories. Animals move: they
        are a moderate risk (the robot tells the user later). A file's entries replace
        those of the same categories.
    """

    __config_numbers_at_least__ = 0.0  # fallguard.config_file.NUMBERS_AT_LEAST

    person_lying: Severity = Severity.CRITICAL
    person_maybe_lying: Severity = Severity.HIGH
    furniture_mid_room: Severity = Severity.MODERATE
    furniture_no_map: Severity = Severity.MODERATE
    default: Severity = Severity.HIGH
    height_unknown: Severity = Severity.MODERATE
    by_category: dict[str, Severity] = field(
        default_factory=lambda: {"animal": Severity.MODERATE},
        metadata=keyed_by("category", CATEGORIES),
    )


_T = TypeVar("_T")


class _InSection(Generic[_T]):
    """A read-only attribute of RulesConfig: the same-named field of one section (of type
    ``_T``)."""

    def __init__(self, section: str) -> None:
        self.section = section

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    @overload
    def __get__(self, obj: None, owner: type | None = None) -> _InSection[_T]: ...
    @overload
    def __get__(self, obj: object, owner: type | None = None) -> _T: ...
    def __get__(self, obj: object, owner: type | None = None) -> _InSection[_T] | _T:
        if obj is None:
            return self
        value: _T = getattr(getattr(obj, self.section), self.name)
        return value


@dataclass(frozen=True)
class RulesConfig:
    """The hazard rules' parameters, one field per rule-file section (see the module doc).

    Every parameter is also readable under its own name (``cfg.max_bottom_height_m`` is
    ``cfg.height.max_bottom_height_m``).

    Attributes
    ----------
    schema, version : str, int
        The rule-file format; a file may state them, other values are refused.
    range, height, map, walls, person, severity
        The sections.
    """

    __config_numbers_at_least__ = 0.0  # fallguard.config_file.NUMBERS_AT_LEAST

    schema: Literal["fallguard.rules"] = "fallguard.rules"
    version: Literal[1] = 1
    range: RangeRules = field(default_factory=RangeRules)
    height: HeightRules = field(default_factory=HeightRules)
    map: MapRules = field(default_factory=MapRules)
    walls: WallRules = field(default_factory=WallRules)
    person: PersonRules = field(default_factory=PersonRules)
    severity: SeverityRules = field(default_factory=SeverityRules)

    detectable_height_m = _InSection[float]("range")
    max_reliable_distance_m = _InSection[float]("range")
    max_bottom_height_m = _InSection[float]("height")
    occluded_max_bottom_height_m = _InSection[float]("height")
    fixed_part_min_occupied_fraction = _InSection[float]("map")
    map_tolerance_m = _InSection[float]("map")
    furniture_wall_distance_m = _InSection[float]("map")
    min_footprint_m = _InSection[float]("map")
    lying_max_top_height_m = _InSection[float]("person")
    lying_min_box_aspect = _InSection[float]("person")
    lying_max_bottom_height_m = _InSection[float]("person")
    lying_top_edge_px = _InSection[float]("person")
    person_lying = _InSection[Severity]("severity")
    person_maybe_lying = _InSection[Severity]("severity")
    furniture_mid_room = _InSection[Severity]("severity")
    furniture_no_map = _InSection[Severity]("severity")
    default = _InSection[Severity]("severity")
    height_unknown = _InSection[Severity]("severity")
    by_category = _InSection[dict[str, Severity]]("severity")

    @classmethod
    def from_file(cls, path: str | Path | None) -> RulesConfig:
        """The defaults overridden by a user rule file (None: the defaults)."""
        if path is None:
            return cls()
        return cls.from_dict(read_toml(path, "rules file"), str(path))

    @classmethod
    def from_dict(cls, data: dict[str, Any], source: str) -> RulesConfig:
        """The defaults overridden by a parsed rule file (its sections as tables)."""
        return dataclass_from_table(cls, data, source)
