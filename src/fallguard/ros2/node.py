"""The fallguard ROS 2 node (rclpy): RGB-D in; hazards, alarms, markers, detections, costmap out.

A managed (lifecycle) node named ``fallguard``:

- configure: reads the parameters, loads the models and rules (``Pipeline``), opens the
  hazard history, starts a name cache (each thing classified once, not per frame:
  :class:`~fallguard.naming.cache.NameCache`), creates the publishers and starts listening
  to ``/tf`` + ``/tf_static``;
- activate: subscribes to color, aligned depth and camera_info and starts the worker;
- deactivate: unsubscribes and stops the worker; cleanup: frees the pipeline, the name
  cache and the store.

With ``node.live`` the node serves the Foxglove channels of ``fallguard run --live`` on
``ws://127.0.0.1:node.live_port`` from configure to cleanup; the worker logs each processed
frame with its ``~/hazards`` document (nothing while inactive).

Subscribes ``color_topic``, ``depth_topic`` (paired by stamp within ``sync_slop_s`` by
:class:`~fallguard.ros2.sync.ApproximatePairer`), ``info_topic`` (latest used), with the
QoS of ``qos`` (``sensor_data`` by default), and ``/tf``, ``/tf_static`` (tf2_msgs, into
:class:`fallguard.io.tf_tree.TfBuffer`; the camera pose is looked up at the image stamp,
waiting up to ``tf_timeout_s``).

Publishes (stamped with the image stamp): ``~/hazards`` (std_msgs/String, the JSON of
``fallguard detect`` plus ``tracking`` and ``node``, as the ROS 1 node), ``~/alarms``
(only new or raised high/critical hazards), ``~/markers`` (MarkerArray: the markers that
changed, the whole state every ``markers_full_period_s`` and to a new subscriber at once:
:class:`~fallguard.output.scene_markers.MarkerStream`), ``~/detections``
(vision_msgs/Detection3DArray, world frame, id = track id), ``~/hazard_costmap``
(nav_msgs/OccupancyGrid, transient local) and ``/diagnostics``. The hazards JSON, the
markers and the detections are built only while something subscribes to them.

Service ``~/enable`` (std_srvs/SetBool): while disabled, pairs are counted and dropped.

Newest frame only: a pair the worker had no time for is dropped, never queued. A bad
message is logged (one line per kind every ``warn_throttle_s``) and skipped.

A node built with ``tune_process=True`` (what :func:`main`, the entry point of ``fallguard
ros2`` and ``python -m fallguard.ros2``, builds: the node owns its process) applies
:func:`fallguard.runtime.tune_process` at the end of each configure, once the models are
loaded, as the ROS 1 node does (cleanup unfreezes the collector again, so that the freed
models are collected); a node built into another application leaves the process as it is.
"""

from __future__ import annotations

import array
import gc
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fallguard import runtime
from fallguard.errors import InputError
from fallguard.frame import CameraIntrinsics, Frame
from fallguard.io.ros_image import frame_from_stamped_msgs
from fallguard.io.tf_tree import TfBuffer, TfLookupError
from fallguard.naming.cache import NameCache
from fallguard.output.costmap import CostmapConfig, CostSource, HazardCostmap
from fallguard.output.node_core import (
    CameraFromInfo,
    LatestSlot,
    LiveView,
    NodeTopics,
    WarnThrottle,
    alarm_payload,
    hazards_payload,
    payload_text,
    run_worker,
)
from fallguard.output.scene_markers import (
    MARKER_QUEUE_DEPTH,
    DetectionSpec,
    MarkerMsgTypes,
    MarkerStream,
    detection_specs,
)
from fallguard.ros2.cdr import detection3d_array_cdr
from fallguard.ros2.env import import_rclpy
from fallguard.ros2.params import ParamSpec, specs_of, tables_from_values
from fallguard.ros2.sync import ApproximatePairer
from fallguard.tracking import HazardMap, HazardMapConfig, TrackedHazard
from fallguard.vocab.hazard import Severity

NODE_NAME = "fallguard"


@dataclass
class NodeSettings(NodeTopics):
    """The ROS 2 node's own parameters (besides the pipeline, tracking and costmap settings).

    The topics, frames, pairing and TF wait are :class:`~fallguard.output.node_core.NodeTopics`'
    (as the ROS 1 node's); the config file's values are the other parameters' defaults.
    """

    #: QoS of the image subscriptions: sensor_data (best effort) or reliable.
    qos: str = "sensor_data"
    #: TF history kept.
    tf_cache_s: float = 10.0
    #: A TF or image stamp this much older than the newest seen means time jumped back (a
    #: recording restarted): that TF edge's history and the pairing queues start anew.
    time_jump_back_s: float = 1.0
    #: Seconds between /diagnostics messages.
    diagnostics_period_s: float = 1.0
    #: Start processing when activated (``~/enable`` switches it).
    enabled: bool = True


def _default_db_path() -> Path:
    import os

    ros_home = Path(os.environ.get("ROS_HOME", Path.home() / ".ros"))
    return ros_home / "fallguard_hazards.db"


def all_param_specs(config_file: str) -> list[ParamSpec]:
    """Every parameter: the node's, then pipeline, tracking, costmap (defaults from the file)."""
    from fallguard.runconfig import load_run_config

    pipeline, tracking = load_run_config(config_file or None)
    return [
        *specs_of(NodeSettings(), "node"),
        *specs_of(pipeline, "pipeline"),
        *specs_of(tracking, "tracking"),
        *specs_of(CostmapConfig(), "costmap"),
    ]


def _stamp_s(stamp: Any) -> float:
    return float(stamp.sec + stamp.nanosec * 1e-9)


def detections_message(specs: list[DetectionSpec], stamp: Any, frame_id: str) -> Any:
    """The Detection3DArray of ``specs`` as an rclpy message (what
    :func:`~fallguard.ros2.cdr.detection3d_array_cdr` packs): class, score, box, id = track
    id; the hypothesis' pose is the box centre."""
    from std_msgs.msg import Header
    from vision_msgs.msg import Detection3D, Detection3DArray, ObjectHypothesisWithPose

    header = Header(stamp=stamp, frame_id=frame_id)
    out = Detection3DArray(header=header)
    for s in specs:
        d = Detection3D(header=header, id=s.id)
        center = d.bbox.center
        center.position.x, center.position.y, center.position.z = s.center_world_m
        center.orientation.w = 1.0
        d.bbox.size.x, d.bbox.size.y, d.bbox.size.z = s.size_m
        hyp = ObjectHypothesisWithPose()
        hyp.hypothesis.class_id, hyp.hypothesis.score = s.class_id, s.score
        hyp.pose.pose = center
        d.results.append(hyp)
        out.detections.append(d)
    return out


def packing_matches_rmw() -> bool:
    """Whether this rmw serializes a Detection3DArray as the bytes
    :func:`~fallguard.ros2.cdr.detection3d_array_cdr` packs (but for the padding): plain
    little-endian CDR, as rmw_fastrtps. A middleware with another encoding gets messages."""
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Header

    sample = [
        DetectionSpec("12", "book/paper", 0.5, (1.0, -2.0, 0.25), (0.3, 0.2, 0.1), Severity.HIGH)
    ]
    stamp = Header().stamp  # a builtin_interfaces/Time
    stamp.sec, stamp.nanosec = 1_800_000_000, 5
    packed = detection3d_array_cdr(sample, stamp.sec, stamp.nanosec, "map")
    reference = serialize_message(detections_message(sample, stamp, "map"))
    return len(packed) == len(reference) and all(
        p == r or p == 0 for p, r in zip(packed, reference, strict=True)
    )


class FallguardNode:
    """Builds the rclpy LifecycleNode; holds the state the callbacks and the worker share."""

    def __init__(
        self,
        rclpy: Any,
        node_name: str = NODE_NAME,
        *,
        tune_process: bool = False,
        **node_kwargs: Any,
    ) -> None:
        from rcl_interfaces.msg import (
            FloatingPointRange,
            IntegerRange,
            ParameterDescriptor,
        )
        from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
        from rclpy.parameter import Parameter

        self.rclpy = rclpy
        #: Tune the process (:func:`fallguard.runtime.tune_process`) after each configure.
        self.tune_process = tune_process
        #: ~/detections as packed CDR bytes (the rmw's encoding, checked at configure).
        self.pack_detections = False
        outer = self

        class _Node(LifecycleNode):
            def on_configure(self, state: Any) -> Any:
                return outer._transition(outer.configure)

            def on_activate(self, state: Any) -> Any:
                result = outer._transition(outer.activate)
                return super().on_activate(state) if result == _OK else result

            def on_deactivate(self, state: Any) -> Any:
                outer.deactivate()
                return super().on_deactivate(state)

            def on_cleanup(self, state: Any) -> Any:
                outer.cleanup()
                return TransitionCallbackReturn.SUCCESS

            def on_shutdown(self, state: Any) -> Any:
                outer.deactivate()
                outer.cleanup()
                outer.finalized = True  # main() then leaves its spin loop
                return TransitionCallbackReturn.SUCCESS

        _OK = TransitionCallbackReturn.SUCCESS
        self._ok, self._failure = _OK, TransitionCallbackReturn.FAILURE
        self.node = _Node(node_name, **node_kwargs)
        self.log = self.node.get_logger()

        # The config file first: its values become the other parameters' defaults.
        config = self.node.declare_parameter(
            "node.config",
            "",
            ParameterDescriptor(description="TOML config; its values are the defaults"),
        ).value
        types = {
            "bool": Parameter.Type.BOOL,
            "int": Parameter.Type.INTEGER,
            "float": Parameter.Type.DOUBLE,
            "str": Parameter.Type.STRING,
            "str[]": Parameter.Type.STRING_ARRAY,
        }
        self.specs = [s for s in all_param_specs(config) if s.name != "node.config"]
        for spec in self.specs:
            desc = ParameterDescriptor(description=spec.description)
            if spec.range is not None and spec.kind == "float":
                lo, hi = spec.range
                desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi)]
            elif spec.range is not None and spec.kind == "int":
                lo, hi = spec.range
                desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
            default = spec.default if spec.default is not None else types[spec.kind]
            self.node.declare_parameter(spec.name, default, desc)
        self.config_file = config

        self.pipeline: Any = None
        self.names: NameCache | None = None
        self.hazard_map: HazardMap | None = None
        self.costmap: HazardCostmap | None = None
        self.settings = NodeSettings()
        self.enabled = True
        self.processed_frames = 0
        self.bad_frames = 0
        self.tf_failures = 0
        self.input_pairs = 0
        #: Color stamp of the last pair made (processed, dropped or disabled).
        self.last_pair_stamp_s = 0.0
        self.disabled_frames = 0
        self.latency_ms: list[float] = []
        self.model_state = "not loaded"
        self._throttle = WarnThrottle(self.settings.warn_throttle_s)
        self._info: Any = None
        self._info_lock = threading.Lock()
        #: (camera_info key, its intrinsics) of the last camera_info converted.
        self._camera = CameraFromInfo()
        # No extrapolation: wait (up to tf_timeout_s) for the sample after the stamp, as tf2.
        self._tf = TfBuffer(extrapolation_tolerance_s=0.0)
        self._tf_cond = threading.Condition()
        self._newest_image_s = [-math.inf, -math.inf]  # per stream, to see time jump back
        #: (stamp, hazard cells) of the last published costmap.
        self._costmap_published: tuple[float, list[tuple[int, int, int]]] | None = None
        self._slot = LatestSlot()
        self._live = LiveView()  # off until configured
        #: The ~/markers arrays (made in configure).
        self._markers: MarkerStream | None = None
        #: Held while the tracks change and while an output is built from them (the worker
        #: and the executor's matched callback of ~/markers).
        self._output_lock = threading.Lock()
        #: Header stamp of the last published frame (the stamp of a whole marker array).
        self._last_stamp: Any = None
        self._pairer: ApproximatePairer | None = None
        self._worker: threading.Thread | None = None
        self._stop = threading.Event()
        self._pubs: dict[str, Any] = {}
        self._subs: list[Any] = []
        self._tf_node: Any = None
        self._tf_executor: Any = None
        self._tf_thread: threading.Thread | None = None
        self._timers: list[Any] = []
        self._started_s = time.monotonic()
        self.finalized = False
        from std_srvs.srv import SetBool

        self.node.create_service(SetBool, "~/enable", self._on_enable)

    # -- lifecycle --------------------------------------------------------------------

    def _transition(self, step: Any) -> Any:
        try:
            step()
        except InputError as exc:
            self.log.error(f"fallguard: {exc}")
            self.model_state = f"failed: {exc}"
            return self._failure
        return self._ok

    def _values(self) -> dict[str, Any]:
        from rclpy.exceptions import ParameterUninitializedException

        values = {}
        for spec in self.specs:
            try:
                values[spec.name] = self.node.get_parameter(spec.name).value
            except ParameterUninitializedException:
                values[spec.name] = None
        return values

    def configure(self) -> None:
        """Parameters -> settings; load the models, the rules and the history; publishers; TF."""
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import OccupancyGrid
        from rclpy.event_handler import PublisherEventCallbacks
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from std_msgs.msg import String
        from tf2_msgs.msg import TFMessage
        from vision_msgs.msg import Detection3DArray
        from visualization_msgs.msg import MarkerArray

        from fallguard.pipeline import Pipeline, PipelineConfig

        tables = tables_from_values(self.specs, self._values())
        node = tables.pop("node", {})
        self.settings = NodeSettings(**{**node, "config": self.config_file})
        if self.settings.qos not in ("sensor_data", "reliable"):
            raise InputError("node.qos", f"{self.settings.qos!r} is not sensor_data or reliable")
        tracking = dict(tables.pop("tracking", {}))
        tracking["db_path"] = (
            self.settings.db_path or tracking.get("db_path") or str(_default_db_path())
        )
        tracking_config = HazardMapConfig.from_dict(tracking, "tracking parameters")
        self.costmap = HazardCostmap(CostmapConfig(**tables.pop("costmap", {})))
        from std_msgs.msg import Header
        from visualization_msgs.msg import Marker

        self._markers = MarkerStream(
            MarkerMsgTypes(Header, Marker, MarkerArray),
            self.settings.world_frame,
            full_period_s=self.settings.markers_full_period_s,
            min_move_m=self.settings.markers_min_move_m,
        )
        self._last_stamp = None
        self._costmap_published = None
        self.pack_detections = packing_matches_rmw()
        if not self.pack_detections:
            self.log.info("fallguard: this rmw does not write plain CDR: ~/detections as messages")
        base_dir = Path(self.config_file).parent if self.config_file else None
        config = PipelineConfig.from_dict(tables, "parameters", base_dir=base_dir)
        self.model_state = "loading"
        self.pipeline = Pipeline(config)
        warm_ms = self.pipeline.warm_up()  # not in the first frames after activation
        self._camera.reset()  # a new pipeline: its sensor is guessed anew
        self.model_state = "loaded"
        self.log.info(f"fallguard: models loaded and warmed up ({warm_ms:.0f} ms)")
        self.names = NameCache(config.naming)
        self.hazard_map = HazardMap(tracking_config)
        self.enabled = self.settings.enabled
        self._pairer = ApproximatePairer(self.settings.sync_slop_s, self.settings.sync_queue_size)
        self._throttle.period_s = self.settings.warn_throttle_s
        self._tf.jump_back_s = self.settings.time_jump_back_s

        n = self.node
        latched = QoSProfile(
            depth=1,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
            reliability=ReliabilityPolicy.RELIABLE,
        )
        self._pubs = {
            "hazards": n.create_lifecycle_publisher(String, "~/hazards", 5),
            "alarms": n.create_lifecycle_publisher(String, "~/alarms", 20),
            # Deeper than the others: an array lost from a full queue leaves a subscriber
            # without those changes until the next whole array.
            "markers": n.create_lifecycle_publisher(
                MarkerArray,
                "~/markers",
                MARKER_QUEUE_DEPTH,
                event_callbacks=PublisherEventCallbacks(matched=self._on_markers_matched),
            ),
            "detections": n.create_lifecycle_publisher(Detection3DArray, "~/detections", 5),
            "costmap": n.create_lifecycle_publisher(OccupancyGrid, "~/hazard_costmap", latched),
            "diagnostics": n.create_lifecycle_publisher(DiagnosticArray, "/diagnostics", 5),
        }
        static_qos = QoSProfile(
            depth=100,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
            reliability=ReliabilityPolicy.RELIABLE,
        )
        # TF on a node and thread of its own (as tf2_ros' listener): were it on the main
        # executor, a busy process would drain the kept-last images faster than the queued
        # TF and look up fresh images in stale TF.
        from rclpy.executors import SingleThreadedExecutor

        self._tf_node = self.rclpy.create_node(f"_{n.get_name()}_tf_listener")
        self._tf_node.create_subscription(TFMessage, "/tf", lambda m: self._on_tf(m, False), 100)
        self._tf_node.create_subscription(
            TFMessage, "/tf_static", lambda m: self._on_tf(m, True), static_qos
        )
        self._tf_executor = SingleThreadedExecutor()
        self._tf_executor.add_node(self._tf_node)
        self._tf_thread = threading.Thread(
            target=self._tf_executor.spin, name="fallguard-tf", daemon=True
        )
        self._tf_thread.start()
        self._timers = [
            n.create_timer(self.settings.diagnostics_period_s, self._publish_diagnostics)
        ]
        self._live = LiveView.start(
            self.settings, self.log.info, self.log.warning, self.pipeline.semantic_map
        )
        self.log.info(
            f"fallguard: configured; world frame {self.settings.world_frame}, "
            f"{len(self.hazard_map.tracks)} live hazards in {tracking_config.db_path}"
        )
        if self.tune_process:
            # Last: the gc freeze covers the models, the publishers and the history.
            tuning = runtime.tune_process()
            self.log.info(
                f"fallguard: malloc top pad {tuning.heap_pad_bytes} bytes, "
                f"{tuning.frozen_objects} objects frozen for the gc"
            )

    def activate(self) -> None:
        from rclpy.qos import QoSProfile, qos_profile_sensor_data
        from sensor_msgs.msg import CameraInfo, Image

        n, s = self.node, self.settings
        qos = qos_profile_sensor_data if s.qos == "sensor_data" else QoSProfile(depth=1)
        self._subs = [
            n.create_subscription(Image, s.color_topic, lambda m: self._on_image(0, m), qos),
            n.create_subscription(Image, s.depth_topic, lambda m: self._on_image(1, m), qos),
            n.create_subscription(CameraInfo, s.info_topic, self._on_info, qos),
        ]
        self._stop.clear()
        self._slot = LatestSlot()
        self._worker = threading.Thread(target=self._run, name="fallguard-worker", daemon=True)
        self._worker.start()
        self.log.info(f"fallguard: active; color {s.color_topic}, depth {s.depth_topic}")

    def deactivate(self) -> None:
        for sub in self._subs:
            self.node.destroy_subscription(sub)
        self._subs = []
        self._stop.set()
        self._slot.close()
        if self._worker is not None and self._worker is not threading.current_thread():
            self._worker.join(timeout=10.0)
        self._worker = None

    def cleanup(self) -> None:
        for pub in self._pubs.values():
            self.node.destroy_publisher(pub)
        for timer in self._timers:
            self.node.destroy_timer(timer)
        self._pubs, self._timers = {}, []
        self._live.close()
        if self._tf_executor is not None and self._tf_thread is not None:
            self._tf_executor.shutdown()
            self._tf_thread.join(timeout=5.0)
            self._tf_node.destroy_node()
        self._tf_executor = self._tf_thread = self._tf_node = None
        if self.hazard_map is not None and self.hazard_map.store is not None:
            self.hazard_map.store.close()
        self.pipeline = self.names = self.hazard_map = self.costmap = None
        self.model_state = "not loaded"
        if self.tune_process:
            # The freed pipeline was frozen with the rest: back within the collector's
            # reach (its reference cycles would never be freed), refrozen at configure.
            gc.unfreeze()

    # -- callbacks (executor thread): keep them tiny ------------------------------------

    def _on_enable(self, request: Any, response: Any) -> Any:
        self.enabled = bool(request.data)
        response.success = True
        response.message = "enabled" if self.enabled else "disabled"
        return response

    def _on_info(self, msg: Any) -> None:
        with self._info_lock:
            self._info = msg

    def _on_markers_matched(self, status: Any) -> None:
        """A new ~/markers subscriber: send the whole marker state now (the node may get
        no frame for a while: a camera that stopped), not only with the next frame."""
        pub = self._pubs.get("markers")
        if status.current_count_change <= 0 or pub is None or not pub.is_activated:
            return
        with self._output_lock:
            if self.hazard_map is None or self._markers is None:
                return
            stamp = self._last_stamp or self.node.get_clock().now().to_msg()
            pub.publish(self._markers.whole(self.hazard_map.tracks, stamp))

    def _on_image(self, stream: int, msg: Any) -> None:
        if self._pairer is None:
            return
        stamp_s = _stamp_s(msg.header.stamp)
        if stamp_s < self._newest_image_s[stream] - self.settings.time_jump_back_s:
            # A restarted recording: stale partners of the old stamps must not block pairing.
            self._pairer = ApproximatePairer(
                self.settings.sync_slop_s, self.settings.sync_queue_size
            )
            self._newest_image_s = [-math.inf, -math.inf]
            self.log.info("fallguard: image time jumped back; pairing restarted")
        self._newest_image_s[stream] = max(self._newest_image_s[stream], stamp_s)
        pair = self._pairer.add(stream, stamp_s, msg)
        if pair is None:
            return
        self.input_pairs += 1
        self.last_pair_stamp_s = _stamp_s(pair[0].header.stamp)
        if not self.enabled:
            self.disabled_frames += 1
            return
        self._slot.put((time.perf_counter(), *pair))

    def _on_tf(self, msg: Any, static: bool) -> None:
        with self._tf_cond:
            for ts in msg.transforms:
                t, q = ts.transform.translation, ts.transform.rotation
                values = (t.x, t.y, t.z, q.x, q.y, q.z, q.w)
                where = f"{ts.header.frame_id}->{ts.child_frame_id}"
                if not all(math.isfinite(v) for v in values):
                    self.tf_failures += 1
                    self._warn("tf_nan", f"ignoring a non-finite transform {where}")
                    continue
                try:
                    restarted = self._tf.add(
                        ts.header.frame_id,
                        ts.child_frame_id,
                        _stamp_s(ts.header.stamp),
                        values[:3],
                        values[3:],
                        static=static,
                    )
                except TfLookupError as exc:
                    self.tf_failures += 1
                    self._warn("tf_bad", f"ignoring transform {where}: {exc}")
                    continue
                if restarted:
                    self.log.info(f"fallguard: TF time jumped back; {where} history restarted")
            self._tf_cond.notify_all()

    # -- the worker ---------------------------------------------------------------------

    def _warn(self, key: str, text: str) -> None:
        if self._throttle.ready(key):
            self.log.warning(f"fallguard: {text}")

    def _on_bad(self, key: str, text: str) -> None:
        self.bad_frames += 1
        self._warn(key, text)

    def _run(self) -> None:
        run_worker(self._slot, self._stop, self.process, self._on_bad)

    def _pose(self, camera_frame: str, stamp_s: float) -> np.ndarray | None:
        """``T_world_camera`` at the stamp, waiting up to ``tf_timeout_s``; None on failure."""
        deadline = time.monotonic() + self.settings.tf_timeout_s
        with self._tf_cond:
            while True:
                try:
                    T = self._tf.lookup(self.settings.world_frame, camera_frame, stamp_s)
                    self._tf.forget_before(stamp_s - self.settings.tf_cache_s)
                    return T
                except TfLookupError as exc:
                    left = deadline - time.monotonic()
                    if left <= 0:
                        self.tf_failures += 1
                        self._warn("tf", f"no pose for {camera_frame}: {exc}")
                        return None
                    self._tf_cond.wait(left)

    def to_frame(self, color_msg: Any, depth_msg: Any) -> Frame:
        """The pair as a Frame, posed from TF (InputError for a bad message)."""
        s = self.settings
        with self._info_lock:
            info = self._info
        if info is None:
            raise InputError(s.info_topic, "no camera_info received yet")
        intrinsics = self._intrinsics(info)
        stamp = color_msg.header.stamp
        stamp_s = _stamp_s(stamp)
        camera_frame = s.camera_frame or color_msg.header.frame_id
        # Convert first: a malformed pair fails at once instead of after a wait for TF.
        frame = frame_from_stamped_msgs(
            color_msg,
            depth_msg,
            intrinsics,
            sec=stamp.sec,
            nanosec=stamp.nanosec,
            color_topic=s.color_topic,
            depth_topic=s.depth_topic,
            source="ros2",
            camera_frame=camera_frame,
        )
        # TfBuffer gives a finite 4x4 float64 (non-finite TF is refused when it arrives).
        frame.T_world_camera = self._pose(camera_frame, stamp_s)
        return frame

    def _intrinsics(self, info: Any) -> CameraIntrinsics:
        """The camera_info's intrinsics (and the sensor guess, :class:`CameraFromInfo`)."""
        return self._camera.intrinsics(
            info.k,
            info.d,
            info.width,
            info.height,
            info.header.frame_id,
            source=self.settings.info_topic,
            pipeline=self.pipeline,
            warn=self.log.warning,
        )

    def process(self, received_s: float, color_msg: Any, depth_msg: Any) -> dict[str, Any]:
        """One pair through the pipeline, then publish everything; returns the hazards JSON."""
        frame = self.to_frame(color_msg, depth_msg)
        result = self.pipeline.process(frame, names=self.names)
        assert self.hazard_map is not None  # set by configure
        with self._output_lock:
            update = self.hazard_map.update(result.hazards, frame, result.floor)
            return self.publish_result(received_s, frame, result, update, color_msg.header)

    def publish_result(
        self, received_s: float, frame: Frame, result: Any, update: Any, header: Any
    ) -> dict[str, Any]:
        """Publish a tracked frame: hazards, alarms, markers, detections, costmap.

        ``update`` is the hazard map's ``HazardMapUpdate`` of the frame's hazards.
        """
        from std_msgs.msg import String

        self.processed_frames += 1
        assert self.hazard_map is not None  # set by configure
        tracks = self.hazard_map.tracks
        latency_ms = (time.perf_counter() - received_s) * 1000.0
        self.latency_ms = [*self.latency_ms[-99:], latency_ms]
        payload = hazards_payload(
            result.to_json(),
            update,
            pose_known=frame.T_world_camera is not None,
            world_frame=self.settings.world_frame,
            tracks=tracks,
            node={
                "processed_frames": self.processed_frames,
                "dropped_frames": self._slot.dropped,
                "bad_frames": self.bad_frames,
                "tf_failures": self.tf_failures,
                "latency_ms": round(latency_ms, 1),
            },
        )
        pubs = self._pubs
        stamp = header.stamp
        # A message nobody subscribes to is not built (hazards and detections are whole
        # messages; a new marker subscriber is sent the whole state). The costmap is
        # latched: a late subscriber gets the last.
        self._last_stamp = stamp
        if self._subscribed("hazards"):
            pubs["hazards"].publish(String(data=payload_text(payload)))
        markers = self.markers(tracks, stamp, frame.timestamp_s)
        if markers is not None:
            pubs["markers"].publish(markers)
        if self._subscribed("detections"):
            specs = detection_specs(result.hazards, update.track_ids)
            pubs["detections"].publish(self.detections(specs, stamp))
        grid = self.occupancy_grid(tracks, frame.timestamp_s, stamp)
        if grid is not None:
            pubs["costmap"].publish(grid)
        alarm = alarm_payload(
            update,
            stamp_s=frame.timestamp_s,
            frame_id=frame.frame_id,
            world_frame=self.settings.world_frame,
        )
        if alarm is not None:
            pubs["alarms"].publish(String(data=payload_text(alarm)))
            for e in update.alarms:
                self.log.warning(
                    f"fallguard ALARM: {e.severity.value} {e.label} #{e.track_id} ({e.kind}) "
                    f"at {e.position_world}"
                )
        self._live.log(frame, payload)
        return payload

    # -- messages -----------------------------------------------------------------------

    def _subscribed(self, output: str) -> bool:
        """Whether anything subscribes to the output's topic now."""
        return bool(self._pubs[output].get_subscription_count() > 0)

    def _header(self, stamp: Any) -> Any:
        from std_msgs.msg import Header

        return Header(stamp=stamp, frame_id=self.settings.world_frame)

    def markers(self, tracks: list[TrackedHazard], stamp: Any, stamp_s: float) -> Any:
        """The frame's MarkerArray in the world frame (the changes, or the whole state:
        :class:`~fallguard.output.scene_markers.MarkerStream`), or None: nothing
        subscribes (then nothing is built) or nothing changed."""
        assert self._markers is not None  # configured
        subscribers = self._pubs["markers"].get_subscription_count()
        return self._markers.frame(tracks, stamp, stamp_s, subscribers)

    def detections(self, specs: list[DetectionSpec], stamp: Any) -> Any:
        """The Detection3DArray in the world frame: class, score, box, id = track id.

        Serialized (:func:`~fallguard.ros2.cdr.detection3d_array_cdr`: packing the bytes
        costs less than rclpy converting the message) where the rmw's encoding is the one
        packed (checked at configure: :func:`packing_matches_rmw`), else as a message.
        """
        frame_id = self.settings.world_frame
        if self.pack_detections:
            return detection3d_array_cdr(specs, stamp.sec, stamp.nanosec, frame_id)
        return detections_message(specs, stamp, frame_id)

    def occupancy_grid(self, tracks: list[TrackedHazard], stamp_s: float, stamp: Any) -> Any:
        """The hazard costmap of the live tracks, or None when it need not be published.

        Confirmed tracks count (and tentative ones if configured). The costmap is updated
        and published when a hazard appeared, cleared or changed cell or severity, or
        ``costmap.publish_period_s`` after the last publication (its decay); in between,
        a frame only compares the hazards' cells.
        """
        from nav_msgs.msg import OccupancyGrid

        cm = self.costmap
        assert cm is not None  # configured
        c = cm.config
        sources = [
            CostSource(t.position_world[0], t.position_world[1], t.severity)
            for t in tracks
            if t.confirmed or c.include_tentative
        ]
        key = sorted((*cm.cell_of(s.x_m, s.y_m), s.severity.rank) for s in sources)
        last = self._costmap_published
        if last is not None and last[1] == key and abs(stamp_s - last[0]) < c.publish_period_s:
            return None
        self._costmap_published = (stamp_s, key)
        grid = cm.update(sources, stamp_s)
        msg = OccupancyGrid(header=self._header(stamp))
        msg.info.map_load_time = stamp
        msg.info.resolution = float(c.resolution_m)
        msg.info.height, msg.info.width = grid.shape
        msg.info.origin.position.x, msg.info.origin.position.y = c.origin_x_m, c.origin_y_m
        msg.info.origin.orientation.w = 1.0
        msg.data = array.array("b", grid.tobytes())
        return msg

    def _publish_diagnostics(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        pub = self._pubs.get("diagnostics")
        if pub is None:
            return
        elapsed_s = max(time.monotonic() - self._started_s, 1e-9)
        lat = sorted(self.latency_ms)
        values = {
            "input_rate_hz": f"{self.input_pairs / elapsed_s:.2f}",
            "processed_rate_hz": f"{self.processed_frames / elapsed_s:.2f}",
            "input_pairs": str(self.input_pairs),
            "last_pair_stamp_s": f"{self.last_pair_stamp_s:.4f}",
            "processed_frames": str(self.processed_frames),
            "dropped_frames": str(self._slot.dropped),
            "disabled_frames": str(self.disabled_frames),
            "bad_frames": str(self.bad_frames),
            "tf_failures": str(self.tf_failures),
            "latency_ms_median": f"{lat[len(lat) // 2]:.1f}" if lat else "",
            "model_state": self.model_state,
            "enabled": str(self.enabled).lower(),
        }
        ok = self.model_state == "loaded" and self.enabled
        status = DiagnosticStatus(
            level=DiagnosticStatus.OK if ok else DiagnosticStatus.WARN,
            name=f"{self.node.get_name()}: fall-hazard detection",
            hardware_id=self.settings.camera_frame or self.settings.color_topic,
            message="running" if ok else ("disabled" if not self.enabled else self.model_state),
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        pub.publish(msg)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``fallguard ros2`` and ``python -m fallguard.ros2``.

    ``argv`` are ROS arguments (``--ros-args -p name:=value --params-file f.yaml -r
    from:=to``). With ``--autostart`` (the default) the node configures and activates
    itself; ``--no-autostart`` leaves it unconfigured for a lifecycle manager. The node
    owns the process: it is tuned at each configure (``tune_process``).
    """
    import sys

    argv = list(sys.argv[1:] if argv is None else argv)
    autostart = "--no-autostart" not in argv
    argv = [a for a in argv if a not in ("--autostart", "--no-autostart")]
    rclpy = import_rclpy()
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init(args=["fallguard", *argv])
    try:
        fg = FallguardNode(rclpy, tune_process=True)
    except InputError as exc:
        print(f"fallguard ros2: error: {exc}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(fg.node)
    if autostart:
        from rclpy.lifecycle import TransitionCallbackReturn

        if fg.node.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            fg.node.destroy_node()
            rclpy.try_shutdown()
            return 2
        fg.node.trigger_activate()
    try:
        while rclpy.ok() and not fg.finalized:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        fg.deactivate()
        fg.cleanup()
        fg.node.destroy_node()
        rclpy.try_shutdown()
    return 0
