"""Write frames (e.g. simulated ones, with their poses) as a ROS bag, with ``rosbags``.

The bag looks like a robot's recording: color and depth aligned to color (default
RealSense topic names), ``camera_info``, and TF ``map -> odom`` (static) ``->
base_footprint`` (moving, two samples around each image stamp) ``-> camera optical
frame`` (static). The reader (:class:`fallguard.io.rosbag.RosbagSource`) gives back
each frame's ``T_world_camera``. Used by the benchmarks; handy to turn a simulated or
recorded sequence into a bag for the ROS tools.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from fallguard.errors import InputError
from fallguard.frame import CameraIntrinsics, Frame
from fallguard.io.ros_image import camera_info_fields, depth_to_image, rgb_to_image

DEFAULT_TOPICS = {
    "color": "/camera/color/image_raw",
    "depth": "/camera/aligned_depth_to_color/image_raw",
    "info": "/camera/color/camera_info",
}
#: Half the gap between the two TF samples written around each image stamp.
TF_SAMPLE_OFFSET_S = 0.01


def typestore_for(ros1: bool) -> Any:
    """The rosbags typestore of ROS 1 Noetic or ROS 2 Humble, with ``tf2_msgs/TFMessage``."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in store.types:  # the ROS 1 store lacks it
        store.register(
            get_types_from_msg(
                "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
            )
        )
    return store


class RosMessages:
    """Builds rosbags message objects (header, Image, CameraInfo, TF) for one typestore."""

    def __init__(self, store: Any, ros1: bool) -> None:
        self.t = store.types
        self.ros1 = ros1

    def header(self, t_s: float, frame_id: str) -> Any:
        ns = round(t_s * 1e9)
        stamp = self.t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
        if self.ros1:
            return self.t["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame_id)
        return self.t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def image(self, t_s: float, frame_id: str, f: Any) -> Any:
        return self.t["sensor_msgs/msg/Image"](
            header=self.header(t_s, frame_id),
            height=f.height,
            width=f.width,
            encoding=f.encoding,
            is_bigendian=f.is_bigendian,
            step=f.step,
            data=f.data,
        )

    def camera_info(self, t_s: float, frame_id: str, intrinsics: CameraIntrinsics) -> Any:
        f = camera_info_fields(intrinsics)
        roi = self.t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        mats = {(k if self.ros1 else k.lower()): f[k] for k in ("D", "K", "R", "P")}
        return self.t["sensor_msgs/msg/CameraInfo"](
            header=self.header(t_s, frame_id),
            height=f["height"],
            width=f["width"],
            distortion_model=f["distortion_model"],
            binning_x=0,
            binning_y=0,
            roi=roi,
            **mats,
        )

    def tf(self, items: list[tuple[float, str, str, np.ndarray]]) -> Any:
        out = []
        for t_s, parent, child, T in items:
            q = Rotation.from_matrix(T[:3, :3]).as_quat()
            out.append(
                self.t["geometry_msgs/msg/TransformStamped"](
                    header=self.header(t_s, parent),
                    child_frame_id=child,
                    transform=self.t["geometry_msgs/msg/Transform"](
                        translation=self.t["geometry_msgs/msg/Vector3"](
                            x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])
                        ),
                        rotation=self.t["geometry_msgs/msg/Quaternion"](
                            x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])
                        ),
                    ),
                )
            )
        return self.t["tf2_msgs/msg/TFMessage"](transforms=out)


def write_frames_bag(
    path: str | Path,
    frames: Sequence[Frame],
    stamps_s: Sequence[float],
    T_base_camera: np.ndarray,
    *,
    fmt: str = "ros1",
    color_encoding: str = "bgr8",
    depth_encoding: str = "16UC1",
    T_map_odom: np.ndarray | None = None,
    topics: dict[str, str] | None = None,
    camera_frame: str = "camera_color_optical_frame",
    depth_delay_s: float = 0.003,
) -> Path:
    """Write ``frames`` (each with ``T_world_camera``) at ``stamps_s`` as a bag.

    Parameters
    ----------
    fmt : str
        ``ros1`` (a ``.bag`` file), ``ros2-sqlite3`` or ``ros2-mcap`` (a bag folder).
    T_base_camera : ndarray (4, 4)
        The static mount of the camera optical frame on ``base_footprint``.
    T_map_odom : ndarray (4, 4), optional
        The static ``map -> odom`` offset (default identity).
    depth_delay_s : float
        Depth stamps lag color by this much (as real drivers do); within the reader's
        pairing tolerance.
    """
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    path = Path(path)
    if len(frames) != len(stamps_s) or not frames:
        raise InputError(path, f"{len(frames)} frames but {len(stamps_s)} stamps")
    if fmt not in ("ros1", "ros2-sqlite3", "ros2-mcap"):
        raise InputError(path, f"unknown bag format {fmt!r} (ros1, ros2-sqlite3, ros2-mcap)")
    ros1 = fmt == "ros1"
    store = typestore_for(ros1)
    m = RosMessages(store, ros1)
    topics = {**DEFAULT_TOPICS, **(topics or {})}
    T_mo = np.eye(4) if T_map_odom is None else np.asarray(T_map_odom, float)
    T_om = np.linalg.inv(T_mo)
    T_cb = np.linalg.inv(np.asarray(T_base_camera, float))
    msgs: list[tuple[int, str, Any, str]] = []

    def put(t_s: float, topic: str, msg: Any, msgtype: str) -> None:
        msgs.append((round(t_s * 1e9), topic, msg, msgtype))

    tf_type = "tf2_msgs/msg/TFMessage"
    t0 = float(stamps_s[0]) - 2 * TF_SAMPLE_OFFSET_S
    put(
        t0,
        "/tf_static",
        m.tf([(t0, "map", "odom", T_mo), (t0, "base_footprint", camera_frame, T_base_camera)]),
        tf_type,
    )
    for frame, t_s in zip(frames, stamps_s, strict=True):
        if frame.T_world_camera is None:
            raise InputError(path, f"frame {frame.frame_id!r} has no pose")
        T_odom_base = T_om @ frame.T_world_camera @ T_cb
        for dt in (-TF_SAMPLE_OFFSET_S, TF_SAMPLE_OFFSET_S):
            put(t_s + dt, "/tf", m.tf([(t_s + dt, "odom", "base_footprint", T_odom_base)]), tf_type)
        color = rgb_to_image(frame.color, color_encoding)
        put(t_s, topics["color"], m.image(t_s, camera_frame, color), "sensor_msgs/msg/Image")
        put(
            t_s,
            topics["info"],
            m.camera_info(t_s, camera_frame, frame.intrinsics),
            "sensor_msgs/msg/CameraInfo",
        )
        if frame.depth_m is not None:
            depth = depth_to_image(frame.depth_m, depth_encoding)
            td = t_s + depth_delay_s
            put(td, topics["depth"], m.image(td, camera_frame, depth), "sensor_msgs/msg/Image")
    msgs.sort(key=lambda x: x[0])
    if ros1:
        writer: Any = Writer1(path)
        serialize = store.serialize_ros1
    else:
        plugin = StoragePlugin.MCAP if fmt == "ros2-mcap" else StoragePlugin.SQLITE3
        writer = Writer2(path, version=9, storage_plugin=plugin)
        serialize = store.serialize_cdr
    with writer:
        conns: dict[str, Any] = {}
        for _, topic, _, msgtype in msgs:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
        for ns, topic, msg, msgtype in msgs:
            writer.write(conns[topic], ns, serialize(msg, msgtype))
    return path
