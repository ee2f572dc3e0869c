"""The fallguard ROS 1 node: RGB-D in, hazards, RViz markers and alarms out.

Subscribes (all ``queue_size=1``: old images are dropped by rospy, not queued)
    ``~color_topic`` sensor_msgs/Image, ``~depth_topic`` sensor_msgs/Image (aligned to
    color), time-synchronized by ``message_filters.ApproximateTimeSynchronizer``, and
    ``~info_topic`` sensor_msgs/CameraInfo (the latest one is used).
Looks up
    ``T_world_camera`` = ``~world_frame`` <- camera frame (``~camera_frame`` or the color
    header's frame_id) in TF at the image stamp (``tf2_ros.Buffer``).
Publishes
    ``~hazards`` std_msgs/String: JSON, the ``fallguard detect`` schema of the frame plus
    ``tracking`` (track id per hazard, live tracks, events);
    ``~markers`` visualization_msgs/MarkerArray: live tracked hazards in the world frame,
    coloured by severity, with text labels: the markers that changed, the whole state every
    ``~markers_full_period_s`` and to each new subscriber when it connects (what a latched
    topic gave; :class:`~fallguard.output.scene_markers.MarkerStream`);
    ``~alarms`` std_msgs/String: JSON, only new (confirmed) or raised ``high``/``critical``
    hazards, for a task executive to interrupt the current task.
Serves (with ``~live``)
    the Foxglove channels of ``fallguard run --live`` on ``ws://127.0.0.1:~live_port``:
    each processed frame's image, annotations, 3D hazards and ``~hazards`` document.

``~hazards`` and ``~markers`` are built only while something subscribes to them.

Keeping up: the synchronizer callback only puts the pair into a one-slot buffer; a
worker thread processes the newest pair and a pair it had no time for is dropped
(counted in ``node.dropped_frames``). A bad message (unknown encoding, size mismatch,
no camera_info, no TF) is logged (throttled) and skipped.

Run it with ``roslaunch fallguard fallguard.launch`` (see docs/ros.md) or
``.venv/bin/python -m fallguard.ros.node _color_topic:=...``.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from fallguard.errors import InputError
from fallguard.frame import CameraIntrinsics, Frame
from fallguard.io.ros_image import frame_from_stamped_msgs
from fallguard.io.tf_tree import transform_matrix
from fallguard.naming.cache import NameCache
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
from fallguard.output.scene_markers import MARKER_QUEUE_DEPTH, MarkerMsgTypes, MarkerStream
from fallguard.ros.env import import_rospy
from fallguard.runtime import tune_process
from fallguard.tracking import HazardMap, HazardMapConfig, TrackedHazard

log = logging.getLogger(__name__)


@dataclass
class NodeParams(NodeTopics):
    """The node's ROS parameters (private namespace, e.g. ``~color_topic``).

    The topics, frames, pairing, TF wait and live view are
    :class:`~fallguard.output.node_core.NodeTopics`' (as the ROS 2 node's).
    """

    #: Overrides of the pipeline config (empty: keep the config's value).
    detector: str = ""
    rules_file: str = ""
    map_file: str = ""
    #: Depth camera preset (``[depth] sensor``: auto, custom, kinect_v1, realsense_d4xx,
    #: oak_d, azure_kinect); empty: the config's (auto: from the camera frame's name,
    #: else the image size).
    sensor: str = ""
    #: Camera height above the floor (m) when TF gives no pose: the floor fit's prior (a
    #: support plane at another height is not the floor); 0: unknown.
    camera_height_m: float = 0.0
    #: Hazard-map parameters (HazardMapConfig fields), e.g. {confirm_after_frames: 3}.
    tracking: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_ros(cls, rospy: Any) -> NodeParams:
        values: dict[str, Any] = {}
        for f in fields(cls):
            name = f"~{f.name}"
            if rospy.has_param(name):
                values[f.name] = rospy.get_param(name)
        return cls(**values)


def _default_db_path() -> Path:
    import os

    ros_home = Path(os.environ.get("ROS_HOME", Path.home() / ".ros"))
    return ros_home / "fallguard_hazards.db"


def build_pipeline(params: NodeParams) -> tuple[Any, HazardMapConfig]:
    """The pipeline and the hazard-map settings from ``~config`` and the overrides.

    ``~config`` is the TOML of :func:`fallguard.runconfig.load_run_config` (pipeline
    tables and ``[tracking]``); ``~tracking`` entries override its ``[tracking]``.
    """
    from fallguard.config_file import apply_overrides
    from fallguard.pipeline import Pipeline
    from fallguard.runconfig import load_run_config

    config, tracking = load_run_config(params.config or None)
    db = params.db_path or tracking.db_path or str(_default_db_path())
    tracking = HazardMapConfig.from_dict(
        {**tracking.to_dict(), **params.tracking, "db_path": db}, "~tracking"
    )
    overrides = {
        "detector": params.detector,
        "rules_file": params.rules_file,
        "map_file": params.map_file,
        "depth.sensor": params.sensor,
        "localization.fallback_camera_height_m": params.camera_height_m,
    }
    given = {k: v for k, v in overrides.items() if v}
    return Pipeline(apply_overrides(config, given, "ROS parameters")), tracking


def frame_from_messages(
    color_msg: Any,
    depth_msg: Any,
    intrinsics: CameraIntrinsics,
    T_world_camera: np.ndarray | None,
    color_topic: str = "color",
    depth_topic: str = "depth",
) -> Frame:
    """A Frame from rospy Image messages (the bag reader's conversion, named by the stamp)."""
    stamp = color_msg.header.stamp
    return frame_from_stamped_msgs(
        color_msg,
        depth_msg,
        intrinsics,
        sec=stamp.secs,
        nanosec=stamp.nsecs,
        color_topic=color_topic,
        depth_topic=depth_topic,
        source="ros",
        camera_frame=color_msg.header.frame_id,
        T_world_camera=T_world_camera,
    )


class FallguardNode:
    """The running node: subscriptions, the worker thread, and the publishers."""

    def __init__(
        self, rospy: Any, params: NodeParams, pipeline: Any, tracking: HazardMapConfig
    ) -> None:
        import message_filters
        import tf2_ros
        from sensor_msgs.msg import CameraInfo, Image
        from std_msgs.msg import Header, String
        from visualization_msgs.msg import Marker, MarkerArray

        self.rospy = rospy
        self.params = params
        self.pipeline = pipeline
        self.hazard_map = HazardMap(tracking)
        # Each thing classified once, not per frame (fallguard.naming.cache).
        self.names = NameCache(pipeline.config.naming)
        self.processed_frames = 0
        self.bad_frames = 0
        self._throttle = WarnThrottle(params.warn_throttle_s)
        self._info: Any = None
        self._info_lock = threading.Lock()
        self._camera = CameraFromInfo()
        self._slot = LatestSlot()
        self._markers = MarkerStream(
            MarkerMsgTypes(Header, Marker, MarkerArray),
            params.world_frame,
            full_period_s=params.markers_full_period_s,
            min_move_m=params.markers_min_move_m,
        )
        #: Held while the tracks change and while an output is built from them (the worker
        #: and the rospy thread of a new ~markers subscriber).
        self._output_lock = threading.Lock()
        #: Header stamp of the last processed frame (the stamp of a whole marker array).
        self._last_stamp: Any = None
        self.live = LiveView.start(params, rospy.loginfo, rospy.logwarn, pipeline.semantic_map)

        self.tf_buffer = tf2_ros.Buffer(cache_time=rospy.Duration(30.0))
        self.tf_listener = tf2_ros.TransformListener(self.tf_buffer)
        self.pub_hazards = rospy.Publisher("~hazards", String, queue_size=5)
        # Not latched: the latched message would be the last changes only; a subscriber
        # that connects is sent the whole state instead (_send_whole_markers).
        outer = self

        class _OnSubscribe(rospy.SubscribeListener):  # type: ignore[misc]
            def peer_subscribe(self, topic: str, topic_publish: Any, peer_publish: Any) -> None:
                outer._send_whole_markers(peer_publish)

        self.pub_markers = rospy.Publisher(
            "~markers",
            MarkerArray,
            queue_size=MARKER_QUEUE_DEPTH,
            subscriber_listener=_OnSubscribe(),
        )
        self.pub_alarms = rospy.Publisher("~alarms", String, queue_size=20)

        # Images are large: a big receive buffer so rospy does not fall behind on one.
        buff = 2**26
        self.sub_info = rospy.Subscriber(params.info_topic, CameraInfo, self._on_info, queue_size=1)
        self.sub_color = message_filters.Subscriber(
            params.color_topic, Image, queue_size=1, buff_size=buff
        )
        self.sub_depth = message_filters.Subscriber(
            params.depth_topic, Image, queue_size=1, buff_size=buff
        )
        self.sync = message_filters.ApproximateTimeSynchronizer(
            [self.sub_color, self.sub_depth], params.sync_queue_size, params.sync_slop_s
        )
        self.sync.registerCallback(self._on_pair)
        self._stop = threading.Event()
        self.worker = threading.Thread(target=self._run, name="fallguard-worker", daemon=True)
        self.worker.start()
        rospy.on_shutdown(self.shutdown)
        rospy.loginfo(
            "fallguard: color %s, depth %s, info %s, world frame %s, %d live hazards in %s",
            params.color_topic,
            params.depth_topic,
            params.info_topic,
            params.world_frame,
            len(self.hazard_map.tracks),
            tracking.db_path,
        )

    @property
    def dropped_frames(self) -> int:
        return self._slot.dropped

    # -- callbacks (rospy threads): keep them tiny ---------------------------------------

    def _on_info(self, msg: Any) -> None:
        with self._info_lock:
            self._info = msg

    def _on_pair(self, color_msg: Any, depth_msg: Any) -> None:
        self._slot.put((color_msg, depth_msg))

    def _send_whole_markers(self, peer_publish: Any) -> None:
        """Send a subscriber that just connected (only it) the whole marker state: the
        node may get no frame for a while (a camera that stopped)."""
        with self._output_lock:
            stamp = self._last_stamp or self.rospy.Time.now()
            peer_publish(self._markers.whole(self.hazard_map.tracks, stamp))

    # -- the worker ----------------------------------------------------------------------

    def _warn(self, key: str, text: str) -> None:
        if self._throttle.ready(key):
            self.rospy.logwarn("fallguard: %s", text)

    def _on_bad(self, key: str, text: str) -> None:
        self.bad_frames += 1
        self._warn(key, text)

    def _run(self) -> None:
        run_worker(self._slot, self._stop, self.process, self._on_bad)

    def _intrinsics(self) -> CameraIntrinsics:
        with self._info_lock:
            info = self._info
        if info is None:
            raise InputError(self.params.info_topic, "no camera_info received yet")
        return self._camera.intrinsics(
            info.K,
            info.D,
            info.width,
            info.height,
            info.header.frame_id,
            source=self.params.info_topic,
            pipeline=self.pipeline,
            warn=self.rospy.logwarn,
        )

    def _pose(self, camera_frame: str, stamp: Any) -> np.ndarray | None:
        import tf2_ros

        try:
            ts = self.tf_buffer.lookup_transform(
                self.params.world_frame,
                camera_frame,
                stamp,
                self.rospy.Duration(self.params.tf_timeout_s),
            )
        except (
            tf2_ros.LookupException,
            tf2_ros.ConnectivityException,
            tf2_ros.ExtrapolationException,
            tf2_ros.TransformException,
        ) as exc:
            self._warn("tf", f"no pose for {camera_frame} in {self.params.world_frame}: {exc}")
            return None
        t, q = ts.transform.translation, ts.transform.rotation
        return transform_matrix([t.x, t.y, t.z], [q.x, q.y, q.z, q.w])

    def process(self, color_msg: Any, depth_msg: Any) -> dict[str, Any]:
        """Run one synchronized pair through the pipeline and publish; returns the payload."""
        started = time.perf_counter()
        camera_frame = self.params.camera_frame or color_msg.header.frame_id
        intrinsics = self._intrinsics()
        T_world_camera = self._pose(camera_frame, color_msg.header.stamp)
        frame = frame_from_messages(
            color_msg,
            depth_msg,
            intrinsics,
            T_world_camera,
            self.params.color_topic,
            self.params.depth_topic,
        )
        result = self.pipeline.process(frame, names=self.names)
        with self._output_lock:
            update = self.hazard_map.update(result.hazards, frame, result.floor)
            return self._publish(frame, result, update, color_msg.header.stamp, started)

    def _publish(
        self, frame: Frame, result: Any, update: Any, stamp: Any, started: float
    ) -> dict[str, Any]:
        """Publish a tracked frame (hazards, markers, alarms); returns the hazards payload.

        ``update`` is the hazard map's ``HazardMapUpdate`` of the frame's hazards; ``started``
        the ``time.perf_counter()`` when the frame's processing began.
        """
        from std_msgs.msg import String

        self.processed_frames += 1
        payload = hazards_payload(
            result.to_json(),
            update,
            pose_known=frame.T_world_camera is not None,
            world_frame=self.params.world_frame,
            tracks=self.hazard_map.tracks,
            node={
                "processed_frames": self.processed_frames,
                "dropped_frames": self.dropped_frames,
                "bad_frames": self.bad_frames,
                "latency_ms": round((time.perf_counter() - started) * 1000.0, 1),
            },
        )
        # A message nobody subscribes to is not built (a new marker subscriber is sent the
        # whole state when it connects).
        self._last_stamp = stamp
        if self.pub_hazards.get_num_connections() > 0:
            self.pub_hazards.publish(String(data=payload_text(payload)))
        markers = self.markers(self.hazard_map.tracks, stamp)
        if markers is not None:
            self.pub_markers.publish(markers)
        alarm = alarm_payload(
            update,
            stamp_s=stamp.to_sec(),
            frame_id=frame.frame_id,
            world_frame=self.params.world_frame,
        )
        if alarm is not None:
            self.pub_alarms.publish(String(data=payload_text(alarm)))
            for e in update.alarms:
                self.rospy.logwarn(
                    "fallguard ALARM: %s %s #%d (%s) at %s",
                    e.severity.value,
                    e.label,
                    e.track_id,
                    e.kind,
                    e.position_world,
                )
        self.live.log(frame, payload)
        return payload

    def markers(self, tracks: list[TrackedHazard], stamp: Any) -> Any:
        """The frame's MarkerArray (the changes, or the whole state: a sphere and a text
        label per live track, :class:`~fallguard.output.scene_markers.MarkerStream`), or
        None: nothing subscribes (then nothing is built) or nothing changed."""
        subscribers = self.pub_markers.get_num_connections()
        return self._markers.frame(tracks, stamp, stamp.to_sec(), subscribers)

    def shutdown(self) -> None:
        self._stop.set()
        self._slot.close()
        if self.worker.is_alive() and threading.current_thread() is not self.worker:
            self.worker.join(timeout=5.0)
        self.live.close()
        if self.hazard_map.store is not None:
            self.hazard_map.store.close()


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m fallguard.ros.node`` (and ``ros/scripts/fallguard_node``)."""
    rospy = import_rospy()
    rospy.init_node("fallguard", argv=argv)
    params = NodeParams.from_ros(rospy)
    try:
        pipeline, tracking = build_pipeline(params)
    except InputError as exc:
        rospy.logfatal("fallguard: %s", exc)
        return 2
    rospy.loginfo("fallguard: models warmed up in %.0f ms", pipeline.warm_up())
    # The node owns its process: tune it once the models are loaded (fallguard.runtime).
    tuning = tune_process()
    rospy.loginfo(
        "fallguard: malloc top pad %d bytes, %d objects frozen for the gc",
        tuning.heap_pad_bytes,
        tuning.frozen_objects,
    )
    FallguardNode(rospy, params, pipeline, tracking)
    rospy.spin()
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
