"""``vision_msgs/Detection3DArray`` serialized directly (CDR), for ``~/detections``.

rclpy converts a message to C field by field, every nested message checked and copied:
for the node's Detection3DArray (a header, a hypothesis, a pose with its covariance and a
box per hazard) that costs more than packing the bytes. :func:`detection3d_array_cdr`
writes the serialized message an rclpy publisher takes as it is (``publish(bytes)``):
``rclpy.serialization.serialize_message``'s bytes of the same message, but for the
alignment padding, zero here and left as it was in rclpy's buffer
(``tests/test_ros2_cdr.py`` compares them); ``fallguard bench ros2`` times the outputs.

The encoding is plain CDR, little-endian (as rmw_fastrtps serializes ROS 2 messages): a
4-byte encapsulation header, then the fields in order, each number aligned to its size
counted from after the header, a string as a uint32 length (with its terminating NUL) and
its UTF-8 bytes and NUL, a sequence as a uint32 count and its items. The node checks at
configure that its rmw writes this encoding (``fallguard.ros2.node.packing_matches_rmw``)
and publishes messages where it does not.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence

from fallguard.output.scene_markers import DetectionSpec

#: The encapsulation header: plain CDR, little-endian, no options.
CDR_LE_HEADER = b"\x00\x01\x00\x00"
#: The doubles after a hypothesis' class_id: score, pose (position, orientation xyzw),
#: its 6x6 covariance, the box's centre pose and its size.
_DOUBLES = struct.Struct("<54d")
_COVARIANCE_ZERO = (0.0,) * 36
_STAMP = struct.Struct("<iI")
_U32 = struct.Struct("<I")
_ZEROS = b"\x00" * 8


def _string(parts: list[bytes], offset: int, text: str) -> int:
    """Append a CDR string at ``offset`` (aligned to 4); the offset after it."""
    data = text.encode() + b"\x00"
    pad = -offset % 4
    parts.append(_ZEROS[:pad] + _U32.pack(len(data)) + data)
    return offset + pad + 4 + len(data)


def _header(parts: list[bytes], offset: int, sec: int, nanosec: int, frame_id: str) -> int:
    """Append a ``std_msgs/Header``; the offset after it."""
    pad = -offset % 4
    parts.append(_ZEROS[:pad] + _STAMP.pack(sec, nanosec))
    return _string(parts, offset + pad + 8, frame_id)


def detection3d_array_cdr(
    specs: Sequence[DetectionSpec], sec: int, nanosec: int, frame_id: str
) -> bytes:
    """The serialized ``Detection3DArray`` of ``specs`` (header and every detection stamped
    ``sec``/``nanosec`` in ``frame_id``).

    Each Detection3D: ``id`` the spec's (track id), one hypothesis (``class_id``,
    ``score``) whose pose is the box centre, orientation identity, covariance zero; the
    box ``center_world_m`` and ``size_m`` (metres, world frame).
    """
    parts: list[bytes] = [CDR_LE_HEADER]
    offset = _header(parts, 0, sec, nanosec, frame_id)
    pad = -offset % 4
    parts.append(_ZEROS[:pad] + _U32.pack(len(specs)))
    offset += pad + 4
    for s in specs:
        offset = _header(parts, offset, sec, nanosec, frame_id)
        pad = -offset % 4
        parts.append(_ZEROS[:pad] + _U32.pack(1))  # results: one hypothesis
        offset = _string(parts, offset + pad + 4, s.class_id)
        pad = -offset % 8
        x, y, z = s.center_world_m
        pose = (x, y, z, 0.0, 0.0, 0.0, 1.0)  # position, identity orientation (xyzw)
        doubles = _DOUBLES.pack(s.score, *pose, *_COVARIANCE_ZERO, *pose, *s.size_m)
        parts.append(_ZEROS[:pad] + doubles)
        offset = _string(parts, offset + pad + _DOUBLES.size, s.id)
    return b"".join(parts)
