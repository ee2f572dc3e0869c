"""The whole system on one RGB-D frame: both paths, fusion, rules.

::

    Frame ─┬─ depth path: floor + depth objects ── naming (ImageNet classifier) ─┐
           └─ RGB path: detector boxes ── localization in depth / on the floor ───┴─
           fusion ── rules (semantic map, heights, categories) ── DetectionResult

``Pipeline`` loads the models once; ``Pipeline.process(frame)`` never raises on a bad
frame: what cannot be done is skipped with a warning (no depth, or all invalid: RGB path
only, positions from the floor ray).

Within a frame the stages run in pipeline order: the depth path, the wall search and the
depth objects that could be a person (the detector runs in its thread meanwhile),
localization, fusion's association of depth pieces to detections, the person stage (the
pose model on person boxes and on those depth objects), naming of the pieces no detection
explains nor the pose model calls a person (and that the range, height and map rules
leave), the fused objects with those names and the people found, the rules.
"""

from __future__ import annotations

import dataclasses
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace
from typing import Any

import numpy as np

from fallguard.depth.noise import NoiseEstimator
from fallguard.depth.types import DepthObject, FloorPlane
from fallguard.depth.walls import VerticalSurface, find_vertical_surfaces
from fallguard.frame import Frame, depth_size_problem
from fallguard.fusion.fuse import associate, build_fused
from fallguard.fusion.people import attach_people
from fallguard.models.types import Detection2D
from fallguard.naming.cache import Assignment, NameCache
from fallguard.naming.cleared import PoseMemory
from fallguard.naming.config import NamingConfig
from fallguard.naming.name import (
    NamedDepthObject,
    apply_labels,
    name_depth_objects,
    pipeline_crop,
)
from fallguard.person import (
    PersonCandidate,
    PersonFinding,
    depth_candidates,
    find_people,
    person_box_candidates,
)
from fallguard.person.find import candidate_position_world_m
from fallguard.pipeline.config import PipelineConfig
from fallguard.pipeline.result import DetectionResult
from fallguard.rgb.localize import LocalizedDetection, localize_detections
from fallguard.rules.config import RulesConfig
from fallguard.rules.judge import RuleContext, apply_rules, ruled_out_by_place
from fallguard.rules.semantic_map import SemanticMap, load_map

#: Side of the blank image of :meth:`Pipeline.warm_up`.
_WARM_UP_IMAGE_PX = 64


@dataclasses.dataclass
class _DepthPeople:
    """The depth candidates of one frame for the person stage, with their world
    positions (None without a pose) and the sequence's pose memory they were checked
    against (None: single frame or no pose)."""

    memory: PoseMemory | None
    candidates: list[PersonCandidate] = dataclasses.field(default_factory=list)
    positions_world_m: list[np.ndarray | None] = dataclasses.field(default_factory=list)


class Pipeline:
    """Fall-hazard detection on RGB-D frames; models are loaded once here.

    Raises
    ------
    InputError
        At construction, for an unknown detector or classifier, a missing model, rule
        or map file (one line).
    """

    def __init__(self, config: PipelineConfig | None = None) -> None:
        from fallguard.models.detector import load_detector

        self.config = cfg = config or PipelineConfig()
        # the RGB path's worker thread, made on first use
        self._pool: ThreadPoolExecutor | None = None
        self.rules = RulesConfig.from_file(cfg.rules_file)
        self.semantic_map: SemanticMap | None = load_map(cfg.map_file) if cfg.map_file else None
        # Two onnxruntime sessions and numpy share the cores: idle worker threads of one
        # must not busy-wait while the other runs (``fallguard bench pipeline``).
        self.detector = load_detector(
            cfg.detector,
            cfg.detector_path,
            score_threshold=cfg.detector_score_threshold,
            intra_op_threads=cfg.detector_threads_used(),
            allow_spinning=False,
            precision=cfg.detector_precision if cfg.detector == "nanodet" else None,
        )
        self.classifier = None
        if cfg.classifier != "none":
            from fallguard.models.classifier import load_classifier

            self.classifier = load_classifier(
                cfg.classifier,
                cfg.classifier_path,
                intra_op_threads=cfg.classifier_threads or cfg.threads,
                allow_spinning=False,
                precision=cfg.classifier_precision,
            )
        self.naming = cfg.naming
        # The floor noise of the camera's sequence, and the sensor guess already reported.
        self.noise = NoiseEstimator()
        self._sensor_warned: str | None = None
        self.pose = None
        if cfg.find_people:
            from fallguard.models.pose import PoseEstimator

            self.pose = PoseEstimator(intra_op_threads=cfg.threads, allow_spinning=False)

    def warm_up(self) -> float:
        """Run each model once on blank input (the classifier at every batch size naming
        can give it), so that the first frames of a sequence do not pay the runtimes' set-up
        of each input shape; returns the time taken in ms. The long-running entry points
        (``fallguard run``, ``detect`` on a source, the ROS nodes) call it after loading."""
        t = time.perf_counter()
        # Any size: the detector and the pose model scale it to their fixed inputs.
        blank = np.zeros((_WARM_UP_IMAGE_PX, _WARM_UP_IMAGE_PX, 3), np.uint8)
        if self.config.parallel_paths:  # in the thread it runs in with a depth frame
            self._executor().submit(self._detect, blank).result()
        else:
            self._detect(blank)
        if self.classifier is not None:
            self.classifier.warm_up(self.naming.max_objects)
        if self.pose is not None:
            self.pose.estimate(blank)
        return _ms(t)

    def use_depth_sensor(self, sensor: str) -> None:
        """Take ``sensor`` (a preset of :mod:`fallguard.depth.sensors`) for ``[depth]
        sensor`` from the next frame on (a ROS node that learnt the camera from its
        camera_info). InputError for an unknown name."""
        self.config = replace(self.config, depth=replace(self.config.depth, sensor=sensor))

    def carried_state(self) -> dict[str, Any]:
        """What the pipeline carries from one frame of a sequence to the next (the floor
        noise), JSON-able: :meth:`restore_state` continues a sequence with it exactly."""
        return {"noise": self.noise.to_json()}

    def restore_state(self, state: dict[str, Any]) -> None:
        """Continue a sequence from :meth:`carried_state` (a resumed ``fallguard run``)."""
        self.noise = NoiseEstimator.from_json(state.get("noise", {}))

    def process(self, frame: Frame, names: NameCache | None = None) -> DetectionResult:
        """Detect and judge the fall hazards of one frame (never raises on frame content).

        ``names``: in a sequence, the runner's one :class:`NameCache`; a depth object that
        matches a thing it has named reuses that thing's labels instead of being
        classified (``NamedDepthObject.from_thing``).
        """
        cfg = self.config
        timings: dict[str, float] = {}
        warnings: list[str] = []
        t_start = time.perf_counter()
        depth_frame = frame if _has_valid_depth(frame, warnings) else None
        no_depth_reason = "no depth"
        if depth_frame is not None and (problem := self._depth_scale_problem(frame)):
            # Depth at the wrong scale is worse than none: it would say "nothing here".
            warnings.append(f"{problem}: depth not used, RGB path only")
            depth_frame, no_depth_reason = None, "depth not used: its scale looks wrong"

        detector_future = None
        if cfg.parallel_paths and depth_frame is not None:
            detector_future = self._executor().submit(self._detect, frame.color)

        t = time.perf_counter()
        floor, objects = self._depth_path(depth_frame, warnings, no_depth_reason)
        timings["depth_path"] = _ms(t)
        t = time.perf_counter()
        # With a map and a pose the map decides what is a wall: no search.
        map_applies = self.semantic_map is not None and frame.T_world_camera is not None
        walls = []
        if depth_frame is not None and not map_applies:
            walls = self._walls(depth_frame, floor, warnings)
        timings["walls"] = _ms(t)
        ctx = RuleContext(
            semantic_map=self.semantic_map,
            has_pose=frame.T_world_camera is not None,
            has_floor=floor.found,
            support_not_floor=floor.support_not_floor,
            image_height_px=frame.shape[0],
            min_size_m=dict(self.naming.min_size_m),
            floor=floor,
            walls=walls,
        )
        # What the place rules (range, height, map, structure) say of each depth object,
        # once: such an object is neither classified nor tried as a person.
        place = [ruled_out_by_place(o, self.rules, ctx) for o in objects]
        # The depth objects that could be a person need no detector box: grouped (and
        # the sequence's clear ones left out) while the detector still runs.
        t = time.perf_counter()
        memory = names.pose_memory if names is not None else None
        depth_people = self._depth_person_candidates(
            frame, depth_frame, floor, objects, place, memory
        )
        person_ms = _ms(t)
        named: list[NamedDepthObject] | None = None
        if detector_future is not None and cfg.classify_while_detecting:
            # The detector is still running in its thread: name the depth objects now,
            # without knowing which ones its boxes will explain.
            t = time.perf_counter()
            named = self._name_objects(frame, objects, None, place, warnings, names)
            timings["classification"] = _ms(t)

        detections = self._detections(frame.color, detector_future, timings, warnings)
        t = time.perf_counter()
        localized = self._localize(frame, depth_frame, detections, floor, warnings)
        timings["localization"] = _ms(t)
        t = time.perf_counter()
        people = self._find_people(frame, depth_frame, floor, detections, depth_people, warnings)
        timings["person"] = person_ms + _ms(t)

        t = time.perf_counter()
        association = associate(localized, objects, cfg.fusion, self.naming.min_size_m)
        association_ms = _ms(t)
        if named is None:
            t = time.perf_counter()
            matches = association.matches()
            named = self._name_objects(
                frame, objects, matches, place, warnings, names, _person_members(people)
            )
            timings["classification"] = _ms(t)

        t = time.perf_counter()
        fused = build_fused(association, named, cfg.fusion, floor, self.naming, cfg.depth)
        fused = attach_people(fused, people, objects, detections, cfg.fusion, floor)
        hazards, ruled_out, rule_warnings = apply_rules(fused, self.rules, ctx)
        warnings.extend(rule_warnings)
        timings["fusion_rules"] = association_ms + _ms(t)
        timings["total"] = _ms(t_start)
        return DetectionResult(
            frame_id=frame.frame_id,
            timestamp_s=float(frame.timestamp_s),
            hazards=hazards,
            ruled_out=ruled_out,
            floor=floor,
            warnings=warnings,
            timings_ms=timings,
            objects=fused,
            image_size_px=(frame.shape[1], frame.shape[0]),
        )

    def _depth_path(
        self, depth_frame: Frame | None, warnings: list[str], no_depth_reason: str
    ) -> tuple[FloorPlane, list[DepthObject]]:
        """The floor and the depth objects (with their stored points); none without depth
        (then the floor's reason is ``no_depth_reason``)."""
        if depth_frame is None:
            return FloorPlane.none(no_depth_reason), []
        prior_m = self.config.localization.fallback_camera_height_m
        try:
            from fallguard.depth.obstacles import detect_obstacles

            floor, objects = detect_obstacles(
                depth_frame, self.config.depth, prior_m, noise=self.noise
            )
        except Exception as exc:  # a bad frame must not stop a robot node
            warnings.append(f"depth path failed ({type(exc).__name__}: {exc}): RGB path only")
            floor, objects = FloorPlane.none("depth path failed"), []
        if floor.sensor_warning and floor.sensor_warning != self._sensor_warned:
            warnings.append(floor.sensor_warning)  # once per camera, not every frame
            self._sensor_warned = floor.sensor_warning
        if floor.support_not_floor:
            warnings.append(
                f"the support plane is not the floor: {floor.reason}"
                + self._floor_scale_hint(depth_frame, floor)
            )
        elif not floor.found:
            warnings.append(f"no floor plane: {floor.reason}")
        _store_points(objects, depth_frame, self.config.footprint_points)
        return floor, objects

    def _depth_scale_problem(self, frame: Frame) -> str | None:
        """Why the frame's depth is at a wrong scale (one line), or None."""
        from fallguard.depth.scale import depth_scale_problem

        assert frame.depth_m is not None
        return depth_scale_problem(frame.depth_m, frame.depth_scale_m, self.config.depth)

    def _floor_scale_hint(self, frame: Frame, floor: FloorPlane) -> str:
        """``" (or the depth scale is wrong: ...)"`` when a common depth scale puts the
        support plane at the floor's expected height; "" otherwise."""
        from fallguard.depth.scale import likely_scale_m, scale_hint

        depth_cfg = self.config.depth
        if frame.T_world_camera is not None:
            expected = float(frame.T_world_camera[2, 3]) - depth_cfg.floor_z_world_m
            tol = depth_cfg.pose_height_tolerance_m
        else:
            expected = self.config.localization.fallback_camera_height_m or float("nan")
            tol = depth_cfg.prior_height_tolerance_m
        given, below = frame.depth_scale_m, floor.support_below_camera_m
        if given is None or not np.isfinite(expected):
            return ""
        scale = likely_scale_m(below, given, expected - tol, expected + tol)
        if scale is None:
            return ""
        return f" (or the depth scale is wrong: {scale_hint(scale, below, given, 'the plane')})"

    def _walls(
        self, depth_frame: Frame, floor: FloorPlane, warnings: list[str]
    ) -> list[VerticalSurface]:
        """The frame's large vertical surfaces (none without a floor or on failure)."""
        assert depth_frame.depth_m is not None  # a depth frame has valid depth
        try:
            return find_vertical_surfaces(
                depth_frame.depth_m,
                depth_frame.intrinsics,
                floor,
                self.config.walls,
                self.config.depth,
            )
        except Exception as exc:  # a bad frame must not stop a robot node
            warnings.append(f"wall search failed ({type(exc).__name__}: {exc})")
            return []

    def _detections(
        self,
        color: np.ndarray,
        future: Future[tuple[list[Detection2D], float, str]] | None,
        timings: dict[str, float],
        warnings: list[str],
    ) -> list[Detection2D]:
        """The detector's boxes: from its thread when it runs there, else run now."""
        t = time.perf_counter()
        if future is not None:
            detections, detector_ms, error = future.result()
            timings["detector_wait"] = _ms(t)
        else:
            detections, detector_ms, error = self._detect(color)
        timings["detector"] = detector_ms
        if error:
            warnings.append(f"detector failed ({error}): depth path only")
        return detections

    def _localize(
        self,
        frame: Frame,
        depth_frame: Frame | None,
        detections: list[Detection2D],
        floor: FloorPlane,
        warnings: list[str],
    ) -> list[LocalizedDetection]:
        """The detections placed in 3D (by depth, else by the floor ray)."""
        depth = None if depth_frame is None else depth_frame.depth_m
        localized = localize_detections(
            detections,
            depth,
            frame.intrinsics,
            self.config.localization,
            floor,
            frame.T_world_camera,
        )
        unplaced = [d for d in localized if d.position_camera_m is None]
        if unplaced:
            warnings.append(
                f"{len(unplaced)} detection(s) without depth or floor plane have no 3D position"
            )
        return localized

    def _depth_person_candidates(
        self,
        frame: Frame,
        depth_frame: Frame | None,
        floor: FloorPlane,
        objects: list[DepthObject],
        place: list[tuple[str, str] | None],
        memory: PoseMemory | None,
    ) -> _DepthPeople:
        """The person-sized depth objects and groups to try with the pose model (none
        when the stage is off or there is no depth).

        The depth objects that the range, height, map or structure rules rule out by their
        place are left out before the candidates are grouped (as they are not classified):
        a body on the floor is not on a table, nor part of a wall, and their footprints
        are not measured. With the sequence's ``memory`` (and a camera pose), candidates
        in which the pose model clearly found no person are not tried again
        (`fallguard.naming.cleared`)."""
        found = _DepthPeople(memory if frame.T_world_camera is not None else None)
        if self.pose is None:
            return found
        if found.memory is not None:
            found.memory.start_frame()  # every frame counts, with or without depth
        if depth_frame is None:
            return found
        free = [i for i, verdict in enumerate(place) if verdict is None]
        candidates = depth_candidates(objects, depth_frame, floor, self.config.person, free)
        for c in candidates:
            p = None
            if found.memory is not None:
                p = candidate_position_world_m(c.members, objects)
                if found.memory.seen_clear(p, c.length_m):
                    continue
            found.candidates.append(c)
            found.positions_world_m.append(p)
        return found

    def _find_people(
        self,
        frame: Frame,
        depth_frame: Frame | None,
        floor: FloorPlane,
        detections: list[Detection2D],
        depth_people: _DepthPeople,
        warnings: list[str],
    ) -> list[PersonFinding]:
        """The people among the person boxes and the depth candidates of
        :meth:`_depth_person_candidates` (none when the stage is off or nothing in view
        could be a person). The depth candidates the pose model clearly rejects are
        remembered in the sequence's memory."""
        if self.pose is None:
            return []
        pcfg = self.config.person
        boxes = person_box_candidates(detections, pcfg)
        candidates = boxes + depth_people.candidates
        if not candidates:
            return []
        # Depth not used (invalid or at a wrong scale): keypoints from the floor ray.
        seen = frame if depth_frame is not None else replace(frame, depth_m=None)
        scores: dict[int, float] = {}
        try:
            people = find_people(seen, floor, candidates, self.pose, pcfg, scores)
        except Exception as exc:  # a pose model failure must not stop the frame
            warnings.append(f"person stage failed ({type(exc).__name__}: {exc})")
            return []
        memory = depth_people.memory
        if memory is not None:
            for k, score in scores.items():
                j = k - len(boxes)
                if j >= 0 and score < pcfg.memory_max_score:
                    c = depth_people.candidates[j]
                    memory.remember(depth_people.positions_world_m[j], c.length_m, score)
        return people

    def _executor(self) -> ThreadPoolExecutor:
        if self._pool is None:
            self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="fallguard-rgb")
        return self._pool

    def _detect(self, color: np.ndarray) -> tuple[list[Detection2D], float, str]:
        """Detector boxes, its time in ms, and an error text ("" if none)."""
        t = time.perf_counter()
        try:
            return self.detector.detect(color), _ms(t), ""
        except Exception as exc:  # a bad frame must not stop a robot node
            return [], _ms(t), f"{type(exc).__name__}: {exc}"

    def _name_objects(
        self,
        frame: Frame,
        objects: list[DepthObject],
        matches: list[int] | None,
        place: list[tuple[str, str] | None],
        warnings: list[str],
        names: NameCache | None = None,
        people: frozenset[int] = frozenset(),
    ) -> list[NamedDepthObject]:
        """Classify the depth objects that need a name, in one batch (see the config).

        ``matches``: each object's detection by the fusion's association (-1: none);
        None when the detector's boxes are not known yet, then every object the place
        rules leave is classified (up to the limit). An object a detection explains is
        classified only with ``classify_matched_objects``. With ``names``, an object
        whose thing the cache has named takes its labels instead; it counts in
        ``naming.max_objects`` as a classified one, so the same objects get a name as in
        a single frame.
        ``place``: each object's verdict of the place rules (None: not ruled out); a
        ruled-out object is not classified.
        ``people``: the objects the pose model found to be (part of) a person, never
        classified."""
        named = [NamedDepthObject(obj=o) for o in objects]
        to_name: list[int] = []
        for i, ruled_out in enumerate(place):
            if i in people:
                named[i].note = "the pose model found a person here, not classified"
                continue
            matched = matches is not None and matches[i] >= 0
            if matched and not self.config.classify_matched_objects:
                named[i].note = "depth piece matched a detector box, not classified"
                continue
            if ruled_out is not None:
                named[i].note = f"not classified: {ruled_out[0]}"
                continue
            to_name.append(i)
        assigned: dict[int, Assignment] = {}
        if names is not None:
            to_name, assigned = self._reuse_names(frame, objects, to_name, named, names)
        if to_name:
            n_reused = len(assigned) - len(to_name) if names is not None else 0
            naming = self.naming
            if n_reused:
                naming = dataclasses.replace(naming, max_objects=naming.max_objects - n_reused)
            self._classify(frame.color, objects, to_name, named, warnings, naming)
        if names is not None:
            self._record_names(frame, objects, to_name, assigned, named, names)
        return named

    def _classify(
        self,
        color: np.ndarray,
        objects: list[DepthObject],
        to_name: list[int],
        named: list[NamedDepthObject],
        warnings: list[str],
        naming: NamingConfig,
    ) -> None:
        """Classify the objects of `to_name` in one batch, into `named`."""
        chosen = [objects[i] for i in to_name]
        try:
            result = name_depth_objects(color, chosen, self.classifier, naming)
        except Exception as exc:  # a classifier failure must not stop the frame
            warnings.append(f"classifier failed ({type(exc).__name__}: {exc})")
            result = name_depth_objects(color, chosen, None, naming)
        for i, n in zip(to_name, result, strict=True):
            named[i] = n

    def _reuse_names(
        self,
        frame: Frame,
        objects: list[DepthObject],
        to_name: list[int],
        named: list[NamedDepthObject],
        names: NameCache,
    ) -> tuple[list[int], dict[int, Assignment]]:
        """Give the objects of `to_name` that the cache has named their thing's labels;
        returns those still to classify, and each object's assignment by index. Only the
        ``naming.max_objects`` nearest may reuse (the ones a single frame would name)."""
        assignments = names.assign([objects[i] for i in to_name], frame.T_world_camera)
        by_range = sorted(
            to_name, key=lambda i: float(np.linalg.norm(objects[i].centroid_camera_m))
        )
        eligible = set(by_range[: max(0, self.naming.max_objects)])
        left = []
        for i, a in zip(to_name, assignments, strict=True):
            if a.reuse and a.thing is not None and i in eligible:
                named[i].crop_px, _ = pipeline_crop(frame.color, objects[i], self.naming)
                apply_labels(named[i], a.thing.labels, self.naming)
                named[i].from_thing = a.thing.thing_id
            else:
                left.append(i)
        return left, dict(zip(to_name, assignments, strict=True))

    def _record_names(
        self,
        frame: Frame,
        objects: list[DepthObject],
        classified: list[int],
        assigned: dict[int, Assignment],
        named: list[NamedDepthObject],
        names: NameCache,
    ) -> None:
        """Tell the cache this frame's labels (of the classified objects) and positions."""
        order = list(assigned)
        done = set(classified)
        labels = [named[i].labels if i in done else None for i in order]
        names.update(
            [objects[i] for i in order], [assigned[i] for i in order], labels, frame.T_world_camera
        )


def make_frame(
    color: np.ndarray,
    depth_m: np.ndarray | None,
    intrinsics: Any,
    T_world_camera: np.ndarray | None = None,
    frame_id: str = "",
    timestamp_s: float = 0.0,
    source: str = "frame",
    depth_scale_m: float | None = None,
) -> tuple[Frame, list[str]]:
    """A Frame from arrays, degrading instead of failing on a depth image of the wrong size.

    Parameters
    ----------
    color : (H, W, 3) uint8 RGB
    depth_m : (H', W') float metres or None
    intrinsics : CameraIntrinsics of the color image
    depth_scale_m : metres per raw unit the depth was read with, when known
        (``Frame.depth_scale_m``, for the depth-scale check)

    Returns
    -------
    (frame, warnings): a depth image of another size than the color is dropped (RGB path
    only) with a warning. A color image of another size than the camera is an InputError.
    """
    warnings: list[str] = []
    if depth_m is not None:
        problem = depth_size_problem(np.shape(depth_m), np.shape(color))
        if problem:
            warnings.append(f"{source}: {problem}: RGB path only")
            depth_m = None
    frame = Frame(
        color=color,
        depth_m=depth_m,
        intrinsics=intrinsics,
        T_world_camera=T_world_camera,
        timestamp_s=timestamp_s,
        frame_id=frame_id,
        depth_scale_m=depth_scale_m if depth_m is not None else None,
    )
    return frame, warnings


def _has_valid_depth(frame: Frame, warnings: list[str]) -> bool:
    """Whether the frame's depth can be used; a warning when not (RGB path only)."""
    if frame.depth_m is None:
        warnings.append("no depth image: RGB path only")
        return False
    if not np.isfinite(frame.depth_m).any():
        warnings.append("depth image has no valid pixel: RGB path only")
        return False
    return True


def _store_points(objects: list[DepthObject], frame: Frame, n_points: int) -> None:
    """Up to ``n_points`` mask points per object: camera-frame (N, 3)
    ``DepthObject.points_camera_m`` (the size of a union of pieces in fusion) and, with a
    pose, world (x, y) ``points_world_xy_m`` (the map rule's footprint). Only the
    object's box of its mask is searched."""
    from fallguard.geometry import backproject_pixels, transform_points

    assert frame.depth_m is not None
    for obj in objects:
        x0, y0, x1, y1 = (int(v) for v in obj.box_px)
        ys, xs = np.nonzero(obj.mask[y0:y1, x0:x1])
        if ys.size == 0:
            continue
        step = max(1, ys.size // max(1, n_points))
        ys, xs = ys[::step] + y0, xs[::step] + x0
        z = frame.depth_m[ys, xs]
        ok = np.isfinite(z)
        pts = backproject_pixels(xs[ok], ys[ok], z[ok], frame.intrinsics)
        obj.points_camera_m = pts
        if frame.T_world_camera is not None:
            obj.points_world_xy_m = transform_points(frame.T_world_camera, pts)[:, :2]


def _person_members(people: list[PersonFinding]) -> frozenset[int]:
    """Indices of the depth objects that are (part of) a person found on depth."""
    depth = [p.candidate for p in people if p.candidate.source == "depth"]
    return frozenset(m for c in depth for m in c.members)


def _ms(t0: float) -> float:
    return (time.perf_counter() - t0) * 1000.0
