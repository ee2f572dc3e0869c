"""The node's Detection3DArray packed as CDR (fallguard.ros2.cdr) against rclpy's serializer."""

from __future__ import annotations

import pytest

from fallguard.output.scene_markers import DetectionSpec
from fallguard.ros2.cdr import detection3d_array_cdr
from fallguard.ros2.env import Ros2UnavailableError, import_rclpy
from fallguard.vocab.hazard import Severity

pytestmark = pytest.mark.ros2

SPECS = [
    DetectionSpec("7", "book/paper", 0.476, (1.04, -0.2277, 0.0144), (0.29, 0.15, 0.026),
                  Severity.HIGH),
    DetectionSpec("", "cable", 0.9, (2.0, 0.5, 0.0), (0.5, 0.02, 0.01), Severity.HIGH),
    DetectionSpec("123", "pet/ñ", 0.1, (-1.0, 0.0, 2.0), (1.0, 1.0, 1.0), Severity.MODERATE),
]  # fmt: skip


@pytest.fixture(scope="module")
def ros():
    try:
        import_rclpy()
    except Ros2UnavailableError as exc:
        pytest.skip(str(exc))
    from rclpy.serialization import deserialize_message, serialize_message
    from vision_msgs.msg import Detection3DArray

    return {
        "serialize": serialize_message,
        "deserialize": deserialize_message,
        "Detection3DArray": Detection3DArray,
    }


def _message(ros, specs, sec, nanosec, frame_id):
    """The Detection3DArray the node publishes as a message (on another rmw)."""
    from builtin_interfaces.msg import Time

    from fallguard.ros2.node import detections_message

    return detections_message(specs, Time(sec=sec, nanosec=nanosec), frame_id)


# Frame names of each length mod 4 (and none): every alignment of what follows them.
@pytest.mark.parametrize("frame_id", ["", "m", "map", "odom", "base_link"])
@pytest.mark.parametrize("n", [0, 1, 2, 3])
def test_packed_detections_are_rclpys_serialization(ros, frame_id, n):
    sec, nanosec = 1_800_000_000, 123_456_789
    got = detection3d_array_cdr(SPECS[:n], sec, nanosec, frame_id)
    msg = _message(ros, SPECS[:n], sec, nanosec, frame_id)
    want = ros["serialize"](msg)
    assert len(got) == len(want)
    assert ros["deserialize"](got, ros["Detection3DArray"]) == msg
    # rclpy leaves its alignment padding uninitialized; ours is zero, all else is equal.
    assert all(g == w or g == 0 for g, w in zip(got, want, strict=True))
    assert got[:4] == b"\x00\x01\x00\x00"  # plain CDR, little-endian


def test_a_detection_holds_the_spec_in_the_world_frame(ros):
    msg = ros["deserialize"](detection3d_array_cdr(SPECS[:1], 5, 6, "map"), ros["Detection3DArray"])
    (d,) = msg.detections
    assert (msg.header.frame_id, d.header.frame_id, d.header.stamp.sec) == ("map", "map", 5)
    assert d.header.stamp.nanosec == 6 and d.id == "7"
    c = d.bbox.center
    assert (c.position.x, c.position.y, c.position.z) == SPECS[0].center_world_m
    assert (c.orientation.x, c.orientation.y, c.orientation.z, c.orientation.w) == (0, 0, 0, 1)
    assert (d.bbox.size.x, d.bbox.size.y, d.bbox.size.z) == SPECS[0].size_m
    (hyp,) = d.results
    assert (hyp.hypothesis.class_id, hyp.hypothesis.score) == ("book/paper", 0.476)
    assert hyp.pose.pose == c and not any(hyp.pose.covariance)


def test_the_node_packs_where_the_rmw_writes_plain_cdr_and_else_sends_messages(ros):
    from types import SimpleNamespace

    from builtin_interfaces.msg import Time

    from fallguard.ros2.node import FallguardNode, packing_matches_rmw

    assert packing_matches_rmw()  # rmw_fastrtps, the wheels' middleware
    stamp = Time(sec=3, nanosec=4)
    node = SimpleNamespace(settings=SimpleNamespace(world_frame="odom"), pack_detections=True)
    packed = FallguardNode.detections(node, SPECS, stamp)
    assert isinstance(packed, bytes)
    node.pack_detections = False
    msg = FallguardNode.detections(node, SPECS, stamp)
    assert isinstance(msg, ros["Detection3DArray"])
    assert ros["deserialize"](packed, ros["Detection3DArray"]) == msg
    assert [d.id for d in msg.detections] == ["7", "", "123"]
