"""The ROS 2 node's per-frame cost on top of ``Pipeline.process``.

    fallguard bench ros2 [--ros2-frames 30]

A node is configured and activated in this process (private DDS domain, localhost only),
and its outputs are subscribed by a second node of the process (not spun): first every
output, then all but the visualization (markers and detections: the node builds only
what is subscribed). Per 640x480 frame of each case it measures what the node adds
around the pipeline: pairing color and depth, converting the rclpy Image messages
to a Frame with the TF pose, and building and publishing the hazards JSON, alarms,
markers, detections and the costmap (the subscribers' side of DDS delivery is not
included). The hazard-map update (tracking, with its SQLite commit) is the tracking
stage, not node overhead: it is reported on its own line. So is rclpy's deserializing of
the messages the node receives (the pair, a camera_info and a TF message, timed as
``rclpy.serialization.deserialize_message``): it is paid per received message, by the
executor thread, for a dropped pair as for a processed one.
Wall and CPU time of the thread are both reported: on a loaded machine the wall time
also counts the waits for a core.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from typing import Any

import numpy as np

from fallguard.bench._timing import measurement, report, summarize_ms

DESCRIPTION = "ROS 2 node overhead over Pipeline.process (sync, conversion, publishing), ms"
#: The node's own work per frame: small next to a pipeline frame (about 10 % of one).
OVERHEAD_TARGET_MS = 3.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ros2-frames", type=int, default=30, help="frames measured")


def _messages(frame: Any, stamp_s: float) -> tuple[Any, Any, Any, Any]:
    """(color, depth, camera_info, tf) rclpy messages of a simulated frame."""
    from geometry_msgs.msg import TransformStamped
    from scipy.spatial.transform import Rotation
    from sensor_msgs.msg import CameraInfo, Image
    from tf2_msgs.msg import TFMessage

    from fallguard.io.ros_image import camera_info_fields, depth_to_image, rgb_to_image

    sec, nsec = int(stamp_s), round((stamp_s % 1) * 1e9)
    out = []
    for f in (rgb_to_image(frame.color, "bgr8"), depth_to_image(frame.depth_m, "16UC1")):
        msg = Image(encoding=f.encoding, height=f.height, width=f.width, step=f.step)
        msg.is_bigendian, msg.data = f.is_bigendian, f.data.tobytes()
        msg.header.frame_id = "camera_color_optical_frame"
        msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
        out.append(msg)
    fields = camera_info_fields(frame.intrinsics)
    info = CameraInfo(width=fields["width"], height=fields["height"])
    info.k, info.d = list(fields["K"]), list(fields["D"])
    T = frame.T_world_camera
    ts = TransformStamped(child_frame_id="camera_color_optical_frame")
    ts.header.frame_id = "map"
    tr, q = ts.transform.translation, ts.transform.rotation
    tr.x, tr.y, tr.z = (float(v) for v in T[:3, 3])
    q.x, q.y, q.z, q.w = (float(v) for v in Rotation.from_matrix(T[:3, :3]).as_quat())
    return out[0], out[1], info, TFMessage(transforms=[ts])


#: The outputs subscribed in each measured case: all of them, and all but the
#: visualization (markers, detections), as on a robot without RViz or Foxglove attached.
CASES: dict[str, tuple[str, ...]] = {
    "every output subscribed": ("hazards", "alarms", "markers", "detections", "costmap"),
    "no visualization subscribed": ("hazards", "alarms", "costmap"),
}
#: Warm-up frames of each case (not measured).
WARMUP_FRAMES = 2


def _listener(rclpy: Any, fg: Any, outputs: tuple[str, ...], timeout_s: float = 10.0) -> Any:
    """A node subscribing to ``outputs`` of ``fg`` (its callbacks never run), once matched
    and once the other outputs have no subscriber."""
    from nav_msgs.msg import OccupancyGrid
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String
    from vision_msgs.msg import Detection3DArray
    from visualization_msgs.msg import MarkerArray

    node = rclpy.create_node(f"{fg.node.get_name()}_listener")
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    kinds = {
        "hazards": (String, 5),
        "alarms": (String, 5),
        "markers": (MarkerArray, 2),
        "detections": (Detection3DArray, 5),
        "costmap": (OccupancyGrid, latched),
    }
    for key in outputs:
        kind, qos = kinds[key]
        node.create_subscription(kind, fg._pubs[key].topic_name, lambda _msg: None, qos)
    deadline = time.monotonic() + timeout_s
    while any((fg._pubs[k].get_subscription_count() > 0) != (k in outputs) for k in kinds):
        if time.monotonic() > deadline:
            raise RuntimeError(f"the benchmark's subscriptions did not match {outputs}")
        time.sleep(0.05)
    return node


def _measure(fg: Any, renders: list[Any], frames: range) -> dict[str, list[float]]:
    """Per frame of ``frames`` (after the warm-up ones): wall times (ms) of the node's steps
    and the pipeline's, and the node's CPU time (ms)."""
    hazard_map = fg.hazard_map
    assert hazard_map is not None  # configured
    from rclpy.serialization import deserialize_message, serialize_message

    out: dict[str, list[float]] = {
        k: [] for k in ("sync_convert", "publish", "pipeline", "tracking", "cpu", "receive")
    }
    for i in frames:
        frame = renders[i % len(renders)]
        stamp_s = 1_800_000_000.0 + i / 15.0
        color, depth, info, tf = _messages(frame, stamp_s)
        for ts in tf.transforms:
            ts.header.stamp = color.header.stamp
        received = [(serialize_message(m), type(m)) for m in (color, depth, info, tf)]
        r0 = time.thread_time()
        for data, kind in received:
            deserialize_message(data, kind)
        receive_ms = (time.thread_time() - r0) * 1e3
        fg._on_tf(tf, static=False)
        fg._on_info(info)
        t0, c0 = time.perf_counter(), time.thread_time()
        fg._on_image(0, color)
        fg._on_image(1, depth)
        received_s, c, d = fg._slot.take(0.0)
        f = fg.to_frame(c, d)
        t1, c1 = time.perf_counter(), time.thread_time()
        result = fg.pipeline.process(f, names=fg.names)
        t2 = time.perf_counter()
        update = hazard_map.update(result.hazards, f, result.floor)
        t2b, c2 = time.perf_counter(), time.thread_time()
        fg.publish_result(received_s, f, result, update, c.header)
        t3, c3 = time.perf_counter(), time.thread_time()
        if i - frames.start >= WARMUP_FRAMES:
            out["sync_convert"].append((t1 - t0) * 1e3)
            out["publish"].append((t3 - t2b) * 1e3)
            out["tracking"].append((t2b - t2) * 1e3)
            out["pipeline"].append((t2 - t1) * 1e3)
            out["cpu"].append((c1 - c0 + c3 - c2) * 1e3)
            out["receive"].append(receive_ms)
    return out


def run(args: argparse.Namespace) -> dict[str, Any]:
    from fallguard.ros2.env import import_rclpy
    from fallguard.ros2.node import FallguardNode
    from fallguard.sim import paper_scene, render

    n = max(3, int(getattr(args, "ros2_frames", 30)))
    os.environ.setdefault("ROS_DOMAIN_ID", str(150 + os.getpid() % 50))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy = import_rclpy()
    renders = [render(paper_scene(camera_x_m=0.05 * i), seed=i)[0] for i in range(3)]
    per_case: dict[str, dict[str, list[float]]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        rclpy.init(args=["bench", "--ros-args", "-p", f"node.db_path:={tmp}/bench.db"])
        try:
            # Tuned as `fallguard ros2` tunes its node (the gc freeze after the models).
            fg = FallguardNode(rclpy, "fallguard_bench", tune_process=True)
            fg.node.trigger_configure()
            fg.node.trigger_activate()
            fg.deactivate()  # the worker: this benchmark calls the steps itself
            first = 0
            for case, outputs in CASES.items():
                listener = _listener(rclpy, fg, outputs)
                frames = range(first, first + n + WARMUP_FRAMES)
                per_case[case] = _measure(fg, renders, frames)
                listener.destroy_node()
                first = frames.stop
            fg.cleanup()
            fg.node.destroy_node()
        finally:
            rclpy.try_shutdown()
    results = []
    for case, t in per_case.items():
        total = [a + b for a, b in zip(t["sync_convert"], t["publish"], strict=True)]
        results += [
            measurement(
                f"{case}: pair + convert Image messages + TF pose", summarize_ms(t["sync_convert"])
            ),
            measurement(f"{case}: build + publish the outputs", summarize_ms(t["publish"])),
            measurement(
                f"{case}: node overhead per frame (sum)", summarize_ms(total), OVERHEAD_TARGET_MS
            ),
            # The same work in CPU time of this thread: on a loaded machine the wall time
            # also counts the waits for a core (compare Pipeline.process unloaded).
            measurement(
                f"{case}: node overhead per frame, CPU time",
                summarize_ms(t["cpu"]),
                OVERHEAD_TARGET_MS,
            ),
        ]
    every = per_case[next(iter(CASES))]
    pipeline_ms = [v for t in per_case.values() for v in t["pipeline"]]
    results += [
        measurement("Pipeline.process (for scale)", summarize_ms(pipeline_ms)),
        # Not node overhead: the hazard map is the tracking stage (as in `fallguard run`).
        measurement(
            "hazard-map update + SQLite commit",
            summarize_ms([v for t in per_case.values() for v in t["tracking"]]),
        ),
        # Not in the sums: per received message (dropped pairs too), CPU time.
        measurement(
            "rclpy deserializing a received pair + camera_info + TF, CPU time",
            summarize_ms([v for t in per_case.values() for v in t["receive"]]),
        ),
    ]
    every_total = [a + b for a, b in zip(every["sync_convert"], every["publish"], strict=True)]
    return report(
        "ros2",
        results,
        frames=n,
        resolution="640x480",
        overhead_share=float(np.median(every_total) / np.median(pipeline_ms)),
        load_average_1min=os.getloadavg()[0],
    )
