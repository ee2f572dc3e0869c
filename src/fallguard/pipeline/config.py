"""The pipeline's settings: one dataclass per stage, read from one TOML file.

The file's ``[pipeline]`` table holds :class:`PipelineConfig`'s own keys, and one table
per stage its settings: ``[localization]``, ``[depth]``, ``[naming]``, ``[fusion]``,
``[person]``
(:func:`fallguard.config_file.dataclass_from_table` parses it all, checking every key).
Each setting has one place: how many depth objects are classified, for instance, is
``[naming] max_objects`` and nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fallguard.config_file import dataclass_from_table, path_field, read_toml
from fallguard.depth.config import DepthConfig
from fallguard.depth.walls import WallConfig
from fallguard.errors import InputError
from fallguard.fusion.fuse import FusionConfig
from fallguard.models.paths import DEFAULT_CLASSIFIER_PRECISION, DEFAULT_NANODET_PRECISION
from fallguard.naming.config import NamingConfig
from fallguard.person.config import PersonConfig
from fallguard.rgb.localize import LocalizeConfig


@dataclass
class PipelineConfig:
    """Everything the pipeline needs, with the defaults of the bundled models.

    Attributes
    ----------
    detector : str
        "nanodet" (bundled), "yolo-onnx" or "darknet".
    detector_path : str or None
        Model file (``.onnx``, or darknet ``.cfg``); None: the bundled NanoDet.
    detector_score_threshold : float
        Keep boxes at least this confident.
    detector_precision : str
        "float32" or "int8": which bundled NanoDet file (without ``detector_path``);
        "bfloat16": the float32 file on OpenVINO with bfloat16 inference (CPUs with native
        bfloat16 only); "auto" (default): bfloat16 where the CPU has it, else float32. The
        default is the one ``models/README.md`` justifies (agreement and speed measured by
        ``fallguard eval quantization`` and ``fallguard bench pipeline``).
    classifier : str
        ImageNet classifier ("efficientnet-lite0" bundled); "none" disables naming.
    classifier_path : str or None
    classifier_precision : str
        As ``detector_precision``, for the classifier, and "mixed": bfloat16 with the
        crops whose two most probable classes are near-ties run again in float32. "auto"
        (default) is mixed where the CPU has native bfloat16 (bfloat16 alone does not pass
        the agreement check, mixed does), else float32.
    classify_matched_objects : bool
        Also classify depth objects that a detector box already explains. Off by
        default: the fusion keeps the detector's label for them unless the classifier is
        very sure (see fallguard.fusion.fuse), and skipping them keeps the frame time.
        Depth objects that the range, height or map rules rule out are never classified.
    classify_while_detecting : bool
        With ``parallel_paths``: classify the depth objects (nearest first, up to the
        limit, matched or not) while the detector still runs, instead of after it. Off by
        default: on 2 cores the two models only compete (no gain measured by ``fallguard
        bench pipeline``) and more crops are classified. The limit and the labels kept per
        object are ``naming.max_objects`` and ``naming.top_k``.
    localization : LocalizeConfig
    depth : DepthConfig
    walls : WallConfig
        The vertical-surface search (the structure rules without a map).
    naming : NamingConfig
    fusion : FusionConfig
    find_people : bool
        Run the person stage (`fallguard.person`): the pose model on the detector's person
        boxes and on the depth objects with a lying body's size, so that a person on the
        floor is found whatever the pose (``fallguard eval hazards --people``). Only
        candidates cost time (``fallguard bench pipeline``).
    person : PersonConfig
        Which candidates are tried and when a pose is a person, and its posture.
    rules_file : str or None
        A rule file overriding some of the :class:`fallguard.rules.RulesConfig` defaults.
    map_file : str or None
        ROS map_server YAML of the home (world frame).
    threads : int
        CPU threads per model forward pass.
    detector_threads : int or None
        Threads of the detector's forward pass; None: 1 for a bfloat16 detector (OpenVINO)
        beside the depth path (``parallel_paths``): each then has a core, which ``fallguard
        bench pipeline`` measured 4 % faster with 7 % less CPU than 2 threads; else
        ``threads``.
    classifier_threads : int or None
        Threads of the classifier's forward pass; None: ``threads``.
    footprint_points : int
        Points per depth object (subsampled) kept for the map rule's world footprint and
        the fusion's size of a union of pieces.
    parallel_paths : bool
        Run the detector in a worker thread while the depth path runs (onnxruntime and
        most numpy work release the GIL, so the two paths overlap on two cores).
    """

    __config_numbers_at_least__ = 0.0  # fallguard.config_file.NUMBERS_AT_LEAST

    detector: str = "nanodet"
    detector_path: str | None = path_field()
    detector_score_threshold: float = 0.35
    detector_precision: str = DEFAULT_NANODET_PRECISION
    classifier: str = "efficientnet-lite0"
    classifier_path: str | None = path_field()
    classifier_precision: str = DEFAULT_CLASSIFIER_PRECISION
    classify_matched_objects: bool = False
    classify_while_detecting: bool = False
    localization: LocalizeConfig = field(default_factory=LocalizeConfig)
    depth: DepthConfig = field(default_factory=DepthConfig)
    walls: WallConfig = field(default_factory=WallConfig)
    naming: NamingConfig = field(default_factory=NamingConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    find_people: bool = True
    person: PersonConfig = field(default_factory=PersonConfig)
    rules_file: str | None = path_field()
    map_file: str | None = path_field()
    threads: int = 2
    detector_threads: int | None = None
    classifier_threads: int | None = None
    footprint_points: int = 400
    parallel_paths: bool = True

    def detector_threads_used(self) -> int:
        """The detector's forward-pass threads (``detector_threads`` with None resolved)."""
        if self.detector_threads is not None:
            return self.detector_threads
        from fallguard.models.paths import resolve_precision

        own_core = (
            self.parallel_paths
            and self.detector == "nanodet"
            and resolve_precision(self.detector_precision) == "bfloat16"
        )
        return 1 if own_core else self.threads

    @classmethod
    def from_file(cls, path: str | Path) -> PipelineConfig:
        """The defaults overridden by a TOML file (see the module doc); relative paths are
        relative to the file."""
        data = read_toml(path, "pipeline config file")
        return cls.from_dict(data, str(path), base_dir=Path(path).parent)

    @classmethod
    def from_dict(
        cls, data: dict[str, Any], source: str = "config", base_dir: Path | None = None
    ) -> PipelineConfig:
        """The defaults overridden by a parsed config document (see :meth:`from_file`)."""
        top = data.get("pipeline")
        for old, new in _MOVED_KEYS.items():
            if isinstance(top, dict) and old in top:
                raise InputError(source, f"[pipeline] {old} is now {new}")
        return dataclass_from_table(cls, data, source, base_dir=base_dir, own_table="pipeline")


#: Former [pipeline] keys, refused with the one place of their setting.
_MOVED_KEYS = {"classify_top_k": "[naming] top_k", "max_classified_objects": "[naming] max_objects"}
