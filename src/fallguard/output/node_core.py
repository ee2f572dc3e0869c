"""What the ROS 1 and the ROS 2 node share, without ROS types.

:class:`NodeTopics` holds the settings both nodes have (topics, frames, pairing, TF
wait); :class:`LatestSlot` hands the newest color/depth pair from the subscription
callbacks to the worker thread, replacing a pair the worker had no time for (dropped,
never queued); :func:`run_worker` is the worker's loop; :class:`WarnThrottle` limits a repeated
warning to one line per period; :class:`LiveView` serves the processed frames over the
Foxglove WebSocket protocol (the ``live`` parameter);
:func:`hazards_payload` and :func:`alarm_payload` build the JSON of ``~hazards`` and
``~alarms`` (:func:`payload_text` writes it); :func:`sensor_from_camera_info` takes the
depth camera's preset from the camera_info's frame name. Markers, detections and the costmap are in
:mod:`fallguard.output.scene_markers` and :mod:`fallguard.output.costmap`.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

from fallguard.depth.sensors import frame_name_guess
from fallguard.errors import InputError
from fallguard.frame import CameraIntrinsics, Frame
from fallguard.io.ros_image import intrinsics_from_camera_info

#: How often an idle worker looks at its stop flag.
WORKER_POLL_S = 0.2
#: Ports the live view may listen on (0: any free port).
LIVE_PORT_RANGE = (0, 65535)
#: Where the live view listens: loopback only (the frames show the inside of a home).
LIVE_HOST = "127.0.0.1"


@dataclass
class NodeTopics:
    """The settings of both ROS nodes (each adds its own fields).

    ``range`` in a field's metadata is its allowed (lowest, highest) value.
    """

    #: Input topics.
    color_topic: str = "/camera/color/image_raw"
    depth_topic: str = "/camera/aligned_depth_to_color/image_raw"
    info_topic: str = "/camera/color/camera_info"
    #: World frame of the hazard map, markers, detections and costmap (z up): ``map`` on a
    #: robot with localization.
    world_frame: str = "map"
    #: Camera optical frame; empty: the color image header's frame_id.
    camera_frame: str = ""
    #: Config file (pipeline tables and [tracking]); empty: the built-in defaults.
    config: str = ""
    #: SQLite hazard history; empty: $ROS_HOME/fallguard_hazards.db (~/.ros).
    db_path: str = ""
    #: Largest color/depth stamp difference of a pair.
    sync_slop_s: float = 0.02
    #: Messages per topic kept to find a pair.
    sync_queue_size: int = 5
    #: How long to wait for TF at the image stamp.
    tf_timeout_s: float = 0.1
    #: Seconds between repeats of one kind of warning.
    warn_throttle_s: float = 5.0
    #: Seconds of image time between whole marker arrays (DELETEALL, then every marker);
    #: the arrays in between hold only the markers that changed (a new subscriber is sent
    #: the whole state at once).
    markers_full_period_s: float = 1.0
    #: A marker is sent again when its hazard moved more than this from where it was drawn
    #: (its track's position is a running mean that wanders by millimetres every frame).
    markers_min_move_m: float = 0.01
    #: Serve each processed frame over the Foxglove WebSocket protocol on 127.0.0.1: the
    #: channels of fallguard run --live (image, annotations, 3D hazards, transforms, JSON).
    live: bool = False
    #: Port of the live view (0: any free port, logged at start).
    live_port: int = field(default=8765, metadata={"range": LIVE_PORT_RANGE})


class LatestSlot:
    """A one-slot buffer: ``put`` replaces an unconsumed item (counted as dropped)."""

    def __init__(self) -> None:
        self._cond = threading.Condition()
        self._item: Any = None
        self._closed = False
        self.dropped = 0

    def put(self, item: Any) -> None:
        with self._cond:
            if self._item is not None:
                self.dropped += 1
            self._item = item
            self._cond.notify()

    def take(self, timeout_s: float) -> Any:
        """The newest item, or None after ``timeout_s`` or when closed."""
        with self._cond:
            if self._item is None and not self._closed:
                self._cond.wait(timeout_s)
            item, self._item = self._item, None
            return item

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._cond.notify_all()


class WarnThrottle:
    """Whether a warning of a kind may be logged now: once per ``period_s`` per kind."""

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self._last: dict[str, float] = {}

    def ready(self, key: str) -> bool:
        now = time.monotonic()
        if now - self._last.get(key, -float("inf")) < self.period_s:
            return False
        self._last[key] = now
        return True


def run_worker(
    slot: LatestSlot,
    stop: threading.Event,
    process: Callable[..., Any],
    on_bad: Callable[[str, str], None],
) -> None:
    """Process the slot's newest item (``process(*item)``) until ``stop`` is set.

    A failing item is reported as ``on_bad(kind, text)`` and the loop goes on: a bad
    message (InputError, kind = its problem's first word) or a pipeline bug must not stop
    the robot.
    """
    while not stop.is_set():
        item = slot.take(WORKER_POLL_S)
        if item is None:
            continue
        try:
            process(*item)
        except InputError as exc:
            on_bad(exc.problem.split(" ")[0], f"skipping bad frame: {exc}")
        except Exception as exc:
            on_bad(type(exc).__name__, f"frame failed: {type(exc).__name__}: {exc}")


class LiveView:
    """A node's Foxglove live view: each processed frame with its ``~hazards`` document.

    The channels are :class:`fallguard.output.foxglove.FoxgloveWriter`'s (the same as
    ``fallguard run --live``), in its own ``world`` and ``camera`` frames so that
    ``docs/foxglove_layout.json`` shows them. :meth:`start` never fails: without the views
    extra, on a port in use or out of range it logs one line and returns a view that is
    off (``log`` does nothing), and the node goes on without it.
    """

    def __init__(self, writer: Any = None) -> None:
        self._writer = writer
        self._lock = threading.Lock()  # the worker logs; shutdown closes from another thread

    @classmethod
    def start(
        cls,
        settings: NodeTopics,
        info: Callable[[str], None],
        warn: Callable[[str], None],
        semantic_map: Any = None,
    ) -> LiveView:
        """The view of ``settings.live`` / ``live_port``, and one line to ``info`` or ``warn``.

        ``semantic_map`` (the pipeline's ``SemanticMap``, optional) is sent as the map grid.
        """
        if not settings.live:
            return cls()
        port = settings.live_port
        lo, hi = LIVE_PORT_RANGE
        if not lo <= port <= hi:
            warn(f"fallguard: live view off: live_port {port} is outside [{lo}, {hi}]")
            return cls()
        try:
            from fallguard.output.foxglove import FoxgloveWriter

            writer = FoxgloveWriter(live=True, host=LIVE_HOST, port=port, semantic_map=semantic_map)
        except ImportError as exc:
            warn(
                f"fallguard: live view off: the views extra is missing ({exc}); "
                "pip install -e '.[views]'"
            )
            return cls()
        except RuntimeError as exc:  # foxglove's bind error, e.g. the port is in use
            warn(f"fallguard: live view off: cannot serve on {LIVE_HOST}:{port}: {exc}")
            return cls()
        info(f"fallguard: Foxglove live view: open ws://{LIVE_HOST}:{writer.port} in Foxglove")
        return cls(writer)

    @property
    def port(self) -> int | None:
        """The port served on (None when off)."""
        with self._lock:
            return None if self._writer is None else int(self._writer.port)

    def log(self, frame: Frame, doc: dict[str, Any]) -> None:
        """Send a processed frame and its ``~hazards`` document (nothing when off)."""
        with self._lock:
            if self._writer is not None:
                self._writer.log_frame(frame, doc)

    def close(self) -> None:
        """Stop the server (the view is off from then on); closing twice is allowed."""
        with self._lock:
            writer, self._writer = self._writer, None
        if writer is not None:
            writer.close()


class _Update(Protocol):
    """What the payloads need of a ``fallguard.tracking.HazardMapUpdate``."""

    @property
    def alarms(self) -> list[Any]: ...

    def to_json(
        self, pose_known: bool, *, world_frame: str | None = None, tracks: Any = None
    ) -> dict[str, Any]: ...


def hazards_payload(
    result_json: dict[str, Any],
    update: _Update,
    *,
    pose_known: bool,
    world_frame: str,
    tracks: list[Any],
    node: dict[str, Any],
) -> dict[str, Any]:
    """The ``~hazards`` document: ``fallguard detect``'s JSON plus ``tracking`` and ``node``.

    ``result_json`` is ``PipelineResult.to_json()`` (extended in place and returned);
    ``node`` the node's counters (processed, dropped and bad frames, latency).
    """
    result_json["tracking"] = update.to_json(pose_known, world_frame=world_frame, tracks=tracks)
    result_json["node"] = node
    return result_json


#: ``json.dumps``' encoder without its check for cycles (a payload is a tree of plain
#: values): the same text, a little faster on every frame's document.
_ENCODER = json.JSONEncoder(check_circular=False)


def payload_text(doc: dict[str, Any]) -> str:
    """The JSON text of a ``~hazards`` or ``~alarms`` document: ``json.dumps(doc)``'s."""
    return _ENCODER.encode(doc)


def alarm_payload(
    update: _Update, *, stamp_s: float, frame_id: str, world_frame: str
) -> dict[str, Any] | None:
    """The ``~alarms`` document of an update (new or raised high/critical hazards), or None."""
    if not update.alarms:
        return None
    return {
        "stamp": stamp_s,
        "frame_id": frame_id,
        "world_frame": world_frame,
        "alarms": [e.to_json() for e in update.alarms],
    }


class CameraFromInfo:
    """The intrinsics of a camera_info, computed again only for a camera_info unlike the
    last one (a camera publishes the same one every frame); on such a one, also the depth
    sensor its frame name gives (:func:`sensor_from_camera_info`)."""

    def __init__(self) -> None:
        self._last: tuple[tuple[Any, ...], CameraIntrinsics] | None = None

    def reset(self) -> None:
        """Forget the last camera_info (a new pipeline: its sensor is guessed anew)."""
        self._last = None

    def intrinsics(
        self,
        K: Any,
        D: Any,
        width: int,
        height: int,
        frame_id: str,
        *,
        source: str,
        pipeline: Any,
        warn: Callable[[str], Any],
    ) -> CameraIntrinsics:
        """``CameraInfo``'s ``K`` (row-major 3x3), ``D``, size and ``header.frame_id`` as
        :class:`CameraIntrinsics` (InputError naming ``source`` for a bad one); a sensor
        guessed for ``pipeline`` is said through ``warn``."""
        key = (tuple(K), tuple(D), width, height, frame_id)
        if self._last is not None and self._last[0] == key:
            return self._last[1]
        intrinsics = intrinsics_from_camera_info(K, width, height, D, source=source)
        if pipeline is not None:
            guessed = sensor_from_camera_info(pipeline, frame_id)
            if guessed is not None:
                warn(f"fallguard: {guessed}")
        self._last = (key, intrinsics)
        return intrinsics


def sensor_from_camera_info(pipeline: Any, frame_id: str) -> str | None:
    """Switch ``pipeline`` (a :class:`~fallguard.pipeline.Pipeline`) to the depth sensor
    preset the camera's frame name ``frame_id`` names, when its ``[depth] sensor`` is
    ``"auto"``; the warning to log once it did, else None (nothing changed: the sensor
    was given, or the name says nothing and the image size stays the guess)."""
    guess = frame_name_guess(pipeline.config.depth.sensor, frame_id)
    if guess is None:
        return None
    pipeline.use_depth_sensor(guess[0])
    return guess[1]
