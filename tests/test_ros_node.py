"""The ROS 1 node against a real roscore, started from its launch file.

A roscore runs on a free port; ``roslaunch fallguard fallguard.launch`` starts the node;
this process publishes simulated frames of the paper scene (fallguard.sim) with the TF
chain map -> odom -> base_footprint -> head_link -> camera optical frame, and checks the
published hazards JSON, RViz markers and alarms. Skips only when ROS 1 is not installed
(``tools/install_system_deps.sh``, run by ``make test``, installs it as root).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fallguard.geometry import head_camera_pose
from fallguard.io.ros_image import camera_info_fields, depth_to_image, rgb_to_image
from fallguard.io.tf_tree import transform_matrix
from fallguard.ros.env import RosUnavailableError, import_rospy
from marker_state import DELETEALL, marker_state

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[1]
COLOR, DEPTH, INFO = (
    "/camera/color/image_raw",
    "/camera/aligned_depth_to_color/image_raw",
    "/camera/color/camera_info",
)
CAMERA_FRAME = "camera_color_optical_frame"
# The robot's head: 1.1 m up, pitched 40 deg down; the optical frame turns x-forward into
# z-forward (REP-103). Composed, this is the simulator's head_camera_pose(1.1, 40).
T_BASE_HEAD = transform_matrix(
    [0.0, 0.0, 1.1], Rotation.from_euler("y", 40, degrees=True).as_quat()
)
T_HEAD_OPTICAL = transform_matrix([0.0, 0.0, 0.0], [-0.5, 0.5, -0.5, 0.5])
T_MAP_ODOM = transform_matrix([0.3, -0.2, 0.0], Rotation.from_euler("z", 8, degrees=True).as_quat())
BOOK_XY = (1.05, -0.22)  # the paper scene's book: a high-risk hazard on the floor
STARTUP_TIMEOUT_S = 90.0
FRAME_TIMEOUT_S = 30.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen, timeout_s: float = 15.0) -> None:
    """SIGINT the process group (what roslaunch/roscore expect), then SIGKILL."""
    if proc.poll() is not None:
        return
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(5)


@pytest.fixture(scope="module")
def rospy():
    if shutil.which("roscore") is None or shutil.which("roslaunch") is None:
        pytest.skip(
            "ROS 1 is not installed (roscore/roslaunch missing); run "
            "`sudo bash tools/install_system_deps.sh`"
        )
    try:
        return import_rospy()
    except RosUnavailableError as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="module")
def ros_env(rospy, tmp_path_factory):
    """A real roscore on a free port; the environment to talk to it."""
    home = tmp_path_factory.mktemp("ros_home")
    port = _free_port()
    env = {
        "ROS_MASTER_URI": f"http://127.0.0.1:{port}",
        "ROS_IP": "127.0.0.1",
        "ROS_HOME": str(home),
        "ROS_LOG_DIR": str(home / "log"),
    }
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    log = (home / "roscore.log").open("w")
    core = subprocess.Popen(
        ["roscore", "-p", str(port)],
        env=os.environ.copy(),
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    import rosgraph

    master = rosgraph.Master("/fallguard_test_probe", master_uri=env["ROS_MASTER_URI"])
    deadline = time.monotonic() + 30.0
    while True:
        try:
            master.getPid()
            master.lookupService("/rosout/get_loggers")  # rosout is up too
            break
        except Exception:
            if core.poll() is not None or time.monotonic() > deadline:
                _stop(core)
                pytest.fail(f"roscore did not start: {(home / 'roscore.log').read_text()[-2000:]}")
            time.sleep(0.2)
    rospy.init_node("fallguard_test", anonymous=True, disable_signals=True)
    yield env | {"home": str(home)}
    rospy.signal_shutdown("tests done")
    _stop(core)
    log.close()
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


class Recorder:
    """Collects the node's outputs."""

    def __init__(self, rospy):
        from std_msgs.msg import String
        from visualization_msgs.msg import MarkerArray

        self.lock = threading.Lock()
        self.hazards: list[dict] = []
        self.alarms: list[dict] = []
        self.markers: list = []
        self.subs = [
            rospy.Subscriber("/fallguard/hazards", String, self._on(self.hazards, json.loads)),
            rospy.Subscriber("/fallguard/alarms", String, self._on(self.alarms, json.loads)),
            rospy.Subscriber("/fallguard/markers", MarkerArray, self._on(self.markers, None)),
        ]

    def _on(self, into, parse):
        def cb(msg):
            with self.lock:
                into.append(parse(msg.data) if parse else msg)

        return cb

    def wait_for_frame(self, stamp_s: float, timeout_s: float = FRAME_TIMEOUT_S) -> dict | None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                for doc in self.hazards:
                    if abs(doc["timestamp_s"] - stamp_s) < 1e-4:
                        return doc
            time.sleep(0.05)
        return None


def _transform_msg(stamp, parent, child, T):
    """A geometry_msgs/TransformStamped of the 4x4 transform ``T`` (parent <- child)."""
    from geometry_msgs.msg import TransformStamped

    ts = TransformStamped()
    ts.header.stamp, ts.header.frame_id, ts.child_frame_id = stamp, parent, child
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    ts.transform.translation.x, ts.transform.translation.y, ts.transform.translation.z = T[:3, 3]
    (
        ts.transform.rotation.x,
        ts.transform.rotation.y,
        ts.transform.rotation.z,
        ts.transform.rotation.w,
    ) = q
    return ts


def _image_msg(stamp, fields):
    """A sensor_msgs/Image of ``ImageFields`` in the camera frame."""
    from sensor_msgs.msg import Image

    msg = Image()
    msg.header.stamp, msg.header.frame_id = stamp, CAMERA_FRAME
    msg.height, msg.width, msg.encoding = fields.height, fields.width, fields.encoding
    msg.is_bigendian, msg.step, msg.data = (
        fields.is_bigendian,
        fields.step,
        fields.data.tobytes(),
    )
    return msg


def _camera_info_msg(header, intrinsics):
    """A sensor_msgs/CameraInfo of ``intrinsics`` with ``header``."""
    from sensor_msgs.msg import CameraInfo

    f = camera_info_fields(intrinsics)
    info = CameraInfo()
    info.header = header
    info.height, info.width, info.distortion_model = (
        f["height"],
        f["width"],
        f["distortion_model"],
    )
    info.D, info.K, info.R, info.P = (list(f[k]) for k in ("D", "K", "R", "P"))
    return info


class Robot:
    """Publishes camera images, camera_info and TF like a robot's drivers."""

    def __init__(self, rospy):
        import tf2_ros
        from sensor_msgs.msg import CameraInfo, Image

        self.rospy = rospy
        self.pub_color = rospy.Publisher(COLOR, Image, queue_size=30)
        self.pub_depth = rospy.Publisher(DEPTH, Image, queue_size=30)
        self.pub_info = rospy.Publisher(INFO, CameraInfo, queue_size=30)
        self.static = tf2_ros.StaticTransformBroadcaster()
        self.tf = tf2_ros.TransformBroadcaster()
        now = rospy.Time.now()
        self.static.sendTransform(
            [
                _transform_msg(now, "map", "odom", T_MAP_ODOM),
                _transform_msg(now, "base_footprint", "head_link", T_BASE_HEAD),
                _transform_msg(now, "head_link", CAMERA_FRAME, T_HEAD_OPTICAL),
            ]
        )

    def publish(
        self,
        frame,
        *,
        color_encoding="bgr8",
        depth_encoding="16UC1",
        corrupt=None,
        tf_lead_s=0.05,
    ):
        """Publish TF for the frame's pose, then its images; returns the stamp (s)."""
        stamp = self.rospy.Time.now()
        T_odom_base = (
            np.linalg.inv(T_MAP_ODOM)
            @ frame.T_world_camera
            @ np.linalg.inv(T_BASE_HEAD @ T_HEAD_OPTICAL)
        )
        for dt in (-0.02, 0.0):  # two samples: the lookup at the stamp needs no extrapolation
            t = stamp + self.rospy.Duration(dt)
            self.tf.sendTransform(_transform_msg(t, "odom", "base_footprint", T_odom_base))
        color = _image_msg(stamp, rgb_to_image(frame.color, color_encoding))
        depth = _image_msg(stamp, depth_to_image(frame.depth_m, depth_encoding))
        if corrupt == "encoding":
            color.encoding = "yuv422"
        elif corrupt == "size":
            depth.data = depth.data[: len(depth.data) // 2]
        info = _camera_info_msg(color.header, frame.intrinsics)
        time.sleep(tf_lead_s)  # TF first, as a robot's TF runs ahead of its camera
        self.pub_info.publish(info)
        self.pub_color.publish(color)
        self.pub_depth.publish(depth)
        return stamp.to_sec()


@pytest.fixture(scope="module")
def sim_frames():
    from fallguard.sim import paper_scene, render

    frames = [render(paper_scene(camera_x_m=0.05 * i), seed=i)[0] for i in range(3)]
    T_base_camera = T_BASE_HEAD @ T_HEAD_OPTICAL
    np.testing.assert_allclose(T_base_camera, head_camera_pose(1.1, 40.0), atol=1e-12)
    return frames


def _launch(work: Path, name: str, *args: str) -> tuple[subprocess.Popen, Path, object]:
    """``roslaunch fallguard fallguard.launch ARGS`` with the package and interpreter under test."""
    env = os.environ.copy()
    env["ROS_PACKAGE_PATH"] = str(REPO / "ros") + os.pathsep + env.get("ROS_PACKAGE_PATH", "")
    env["FALLGUARD_PYTHON"] = sys.executable  # the environment under test
    log_path = work / f"{name}.log"
    log = log_path.open("w")
    proc = subprocess.Popen(
        ["roslaunch", "fallguard", "fallguard.launch", f"camera_frame:={CAMERA_FRAME}", *args],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    return proc, log_path, log


def _wait_connected(proc, log_path, *endpoints) -> None:
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while any(e.get_num_connections() == 0 for e in endpoints):
        if proc.poll() is not None or time.monotonic() > deadline:
            _stop(proc)
            pytest.fail(f"the node did not come up: {log_path.read_text()[-3000:]}")
        time.sleep(0.2)
    time.sleep(0.5)


# The node's config: the pipeline's defaults, hazards confirmed after 2 frames.
CONFIG_TOML = """
[pipeline]
detector = "nanodet"

[tracking]
confirm_after_frames = 2
clear_after_empty_views = 3
"""


@pytest.fixture(scope="module")
def node(ros_env, rospy, tmp_path_factory):
    """The node, started by roslaunch from ros/launch/fallguard.launch."""
    work = tmp_path_factory.mktemp("node")
    db = work / "hazards.db"
    config = work / "fallguard.toml"
    config.write_text(CONFIG_TOML)
    proc, log_path, log = _launch(work, "roslaunch", f"db_path:={db}", f"config:={config}")
    recorder = Recorder(rospy)
    robot = Robot(rospy)
    _wait_connected(proc, log_path, robot.pub_color, robot.pub_depth, recorder.subs[0])
    state = {
        "proc": proc,
        "recorder": recorder,
        "robot": robot,
        "db": db,
        "log": log_path,
        "work": work,
        "config": config,
        "logs": [log],
    }
    yield state
    _stop(state["proc"])
    for f in state["logs"]:
        f.close()


def test_node_publishes_hazards_markers_and_alarms(node, sim_frames):
    robot, rec = node["robot"], node["recorder"]
    docs = []
    for i in range(4):
        stamp = robot.publish(sim_frames[i % len(sim_frames)])
        doc = rec.wait_for_frame(stamp)
        assert doc is not None, f"no hazards for frame {i}: {node['log'].read_text()[-3000:]}"
        docs.append(doc)
    for doc in docs:
        assert doc["schema"] == "fallguard.detections"
        assert doc["tracking"]["pose_known"] and doc["tracking"]["world_frame"] == "map"
        assert doc["floor"]["found"] and doc["floor"]["camera_height_m"] == pytest.approx(
            1.1, abs=0.05
        )
        assert len(doc["tracking"]["track_ids"]) == len(doc["hazards"]) > 0
    # The book is found in every frame, at its place in the map, always as the same track.
    book_ids = []
    for doc in docs:
        near = [
            (h, tid)
            for h, tid in zip(doc["hazards"], doc["tracking"]["track_ids"], strict=True)
            if np.hypot(h["position_world"][0] - BOOK_XY[0], h["position_world"][1] - BOOK_XY[1])
            < 0.2
        ]
        assert near, [h["position_world"] for h in doc["hazards"]]
        assert near[0][0]["severity"] == "high"
        book_ids.append(near[0][1])
    assert len(set(book_ids)) == 1
    book_id = book_ids[0]

    # Alarms: confirmed after 2 frames, high or critical only, each hazard once.
    deadline = time.monotonic() + 5
    while not rec.alarms and time.monotonic() < deadline:
        time.sleep(0.05)
    with rec.lock:
        alarms = [a for msg in rec.alarms for a in msg["alarms"]]
    assert any(a["track_id"] == book_id and a["kind"] == "confirmed" for a in alarms), alarms
    assert all(a["severity"] in ("high", "critical") for a in alarms)
    confirmed_alarms = [a["track_id"] for a in alarms if a["kind"] == "confirmed"]
    assert len(confirmed_alarms) == len(set(confirmed_alarms))
    assert rec.alarms[0]["world_frame"] == "map"
    assert abs(rec.alarms[0]["stamp"] - docs[1]["timestamp_s"]) < 1e-4  # the 2nd frame confirms

    # Markers (what RViz shows, every array applied in order): a sphere and a label per
    # live hazard, in the map frame, coloured by severity.
    time.sleep(0.3)
    with rec.lock:
        markers = list(marker_state(rec.markers).values())
    spheres = {m.id: m for m in markers if m.type == 2}  # SPHERE
    texts = {m.id: m for m in markers if m.type == 9}  # TEXT_VIEW_FACING
    live = docs[-1]["tracking"]["tracks"]
    assert set(spheres) == set(texts) == {t["track_id"] for t in live}
    book = spheres[book_id]
    assert book.header.frame_id == "map"
    assert np.hypot(book.pose.position.x - BOOK_XY[0], book.pose.position.y - BOOK_XY[1]) < 0.2
    assert (book.color.r, book.color.g, book.color.b) == pytest.approx((1.0, 0.35, 0.0))
    assert book.color.a == pytest.approx(0.9)  # confirmed
    assert texts[book_id].text.startswith(f"#{book_id} ") and "(high)" in texts[book_id].text
    moderate = [t["track_id"] for t in live if t["severity"] == "moderate"]
    assert moderate and all(spheres[i].color.g == pytest.approx(0.8) for i in moderate)

    # The history is in the node's SQLite file, readable while the node runs (WAL).
    db = sqlite3.connect(node["db"])
    rows = db.execute("SELECT kind, track_id FROM events WHERE track_id = ?", (book_id,)).fetchall()
    db.close()
    assert [k for k, _ in rows][:2] == ["appeared", "confirmed"]
    node["book_id"] = book_id


#: A viewer in a process of its own (a new connection to ~markers; subscribers in one
#: rospy process share theirs): prints the first MarkerArray it gets as JSON.
LATE_VIEWER = r"""
import json, sys
from fallguard.ros.env import import_rospy
rospy = import_rospy()
from visualization_msgs.msg import MarkerArray
rospy.init_node("late_viewer", anonymous=True)
msg = rospy.wait_for_message(sys.argv[1], MarkerArray, timeout=float(sys.argv[2]))
print(json.dumps([
    [m.action, m.ns, m.id, m.type, m.text, [m.pose.position.x, m.pose.position.y,
     m.pose.position.z], m.frame_locked]
    for m in msg.markers
]))
"""


def test_a_late_marker_subscriber_gets_the_whole_state(node):
    """~markers' arrays hold changes, so it is not latched: a subscriber connecting while no
    frame comes is sent the whole state (what a latched topic gave): a DELETEALL, then the
    markers of every live track at its place, the same set the first subscriber holds."""
    book_id = node.get("book_id")
    assert book_id is not None, "needs test_node_publishes_hazards_markers_and_alarms"
    rec = node["recorder"]
    with rec.lock:
        last = rec.hazards[-1]
        drawn = marker_state(rec.markers)
    env = {**os.environ, "PYTHONPATH": str(REPO / "src")}
    out = subprocess.run(
        [sys.executable, "-c", LATE_VIEWER, "/fallguard/markers", str(FRAME_TIMEOUT_S)],
        env=env,
        capture_output=True,
        text=True,
        timeout=STARTUP_TIMEOUT_S,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    markers = json.loads(out.stdout.strip().splitlines()[-1])
    assert markers[0][0] == DELETEALL
    assert all(m[0] == 0 and m[6] for m in markers[1:])  # ADD, frame-locked
    live = {t["track_id"]: t for t in last["tracking"]["tracks"]}
    assert {(m[1], m[2]) for m in markers[1:]} == set(drawn)
    spheres = {m[2]: m for m in markers[1:] if m[3] == 2}
    assert set(spheres) == set(live) and book_id in spheres
    for tid, m in spheres.items():  # the JSON rounds to 0.1 mm
        np.testing.assert_allclose(m[5], live[tid]["position_world"], atol=2e-4)
    assert spheres[book_id][4] == "" and any(
        m[4].startswith(f"#{book_id} ") for m in markers if m[3] == 9
    )


def test_node_survives_bad_messages(node, sim_frames):
    robot, rec = node["robot"], node["recorder"]
    good = robot.publish(sim_frames[0])
    before = rec.wait_for_frame(good)
    assert before is not None
    bad_stamps = [robot.publish(sim_frames[1], corrupt="encoding")]
    time.sleep(1.5)
    bad_stamps.append(robot.publish(sim_frames[1], corrupt="size"))
    time.sleep(1.5)
    bad_stamps.append(robot.publish(sim_frames[1], depth_encoding="32FC1", color_encoding="rgb8"))
    after = rec.wait_for_frame(bad_stamps[-1])
    assert after is not None, node["log"].read_text()[-3000:]
    assert all(rec.wait_for_frame(s, timeout_s=0.1) is None for s in bad_stamps[:2])
    assert after["node"]["bad_frames"] - before["node"]["bad_frames"] == 2
    assert after["hazards"]  # the 32FC1 / rgb8 frame is read as well as bgr8 / 16UC1
    assert node["proc"].poll() is None
    log = node["log"].read_text()
    assert "unsupported color encoding 'yuv422'" in log
    assert "data has" in log  # the truncated depth image


def test_node_keeps_up_by_dropping_old_frames(node, sim_frames):
    robot, rec = node["robot"], node["recorder"]
    with rec.lock:
        n_before = len(rec.hazards)
    stamps = []
    # A burst far faster than any pipeline runs (the pipeline alone takes ~40 ms a frame):
    # the node must drop frames rather than queue them.
    for i in range(24):
        stamps.append(robot.publish(sim_frames[i % len(sim_frames)], tf_lead_s=0.005))
    last = rec.wait_for_frame(stamps[-1])
    assert last is not None, "the newest frame must be processed"
    time.sleep(1.0)
    with rec.lock:
        processed = [d["timestamp_s"] for d in rec.hazards[n_before:]]
    assert len(processed) < len(stamps)
    assert processed == sorted(processed)  # never an older frame after a newer one
    assert last["node"]["dropped_frames"] > 0


def test_node_without_camera_info_warns_and_goes_on(node, sim_frames, rospy):
    from std_msgs.msg import String

    work = node["work"]
    proc, log_path, log = _launch(
        work,
        "noinfo",
        "node_name:=fallguard_noinfo",
        "info_topic:=/camera/none/camera_info",
        f"db_path:={work / 'noinfo.db'}",
    )
    got = []
    sub = rospy.Subscriber("/fallguard_noinfo/hazards", String, lambda m: got.append(m.data))
    try:
        robot = node["robot"]
        _wait_connected(proc, log_path, sub)
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while "no camera_info received yet" not in log_path.read_text():
            assert time.monotonic() < deadline, log_path.read_text()[-3000:]
            robot.publish(sim_frames[0])
            time.sleep(0.5)
        robot.publish(sim_frames[0])
        time.sleep(1.0)
        assert proc.poll() is None and got == []
    finally:
        sub.unregister()
        _stop(proc)
        log.close()


def test_node_restart_reloads_live_hazards(node, sim_frames, rospy):
    """Stop the node and start it again on the same database: same ids, no repeated alarm."""
    book_id = node.get("book_id")
    assert book_id is not None, "needs test_node_publishes_hazards_markers_and_alarms"
    rec, robot = node["recorder"], node["robot"]
    _stop(node["proc"])
    with rec.lock:
        n_alarms, n_markers = len(rec.alarms), len(rec.markers)
    proc, log_path, log = _launch(
        node["work"], "restart", f"db_path:={node['db']}", f"config:={node['config']}"
    )
    node["proc"] = proc
    node["logs"].append(log)
    _wait_connected(proc, log_path, robot.pub_color, robot.pub_depth, rec.subs[0])
    assert re.search(r"world frame map, [1-9][0-9]* live hazards", log_path.read_text())
    # Before any frame: the restarted node sends the reloaded hazards' markers to the
    # reconnected viewer (a whole state: DELETEALL first).
    deadline = time.monotonic() + FRAME_TIMEOUT_S
    while len(rec.markers) == n_markers and time.monotonic() < deadline:
        time.sleep(0.05)
    with rec.lock:
        reloaded = rec.markers[n_markers]
    assert reloaded.markers[0].action == DELETEALL
    assert book_id in {m.id for m in reloaded.markers[1:] if m.type == 2}
    doc = rec.wait_for_frame(robot.publish(sim_frames[0]))
    assert doc is not None, log_path.read_text()[-3000:]
    live_before = {t["track_id"] for t in doc["tracking"]["tracks"]}
    assert book_id in live_before
    ids = doc["tracking"]["track_ids"]
    books = [
        tid
        for h, tid in zip(doc["hazards"], ids, strict=True)
        if np.hypot(h["position_world"][0] - BOOK_XY[0], h["position_world"][1] - BOOK_XY[1]) < 0.2
    ]
    assert books == [book_id]
    assert not any(
        e["kind"] == "appeared" and e["track_id"] == book_id for e in doc["tracking"]["events"]
    )
    time.sleep(0.5)
    with rec.lock:
        new_alarms = [a for m in rec.alarms[n_alarms:] for a in m["alarms"]]
    assert all(a["track_id"] != book_id for a in new_alarms)  # already alarmed before


def test_node_clears_a_hazard_whose_place_is_seen_empty(node):
    """The book is taken away: after 3 views of the empty floor there (the config's M),
    it is cleared; the markers drop it and the history says so."""
    from fallguard.sim import empty_floor_scene, render

    book_id = node.get("book_id")
    assert book_id is not None, "needs test_node_publishes_hazards_markers_and_alarms"
    rec, robot = node["recorder"], node["robot"]
    docs = []
    for i in range(3):
        frame = render(empty_floor_scene(), seed=20 + i)[0]
        doc = rec.wait_for_frame(robot.publish(frame))
        assert doc is not None, node["log"].read_text()[-3000:]
        docs.append(doc)
    cleared_at = [
        [e["track_id"] for e in d["tracking"]["events"] if e["kind"] == "cleared"] for d in docs
    ]
    assert book_id not in cleared_at[0] + cleared_at[1] and book_id in cleared_at[2]
    assert book_id not in {t["track_id"] for t in docs[-1]["tracking"]["tracks"]}
    time.sleep(0.3)
    with rec.lock:
        drawn = marker_state(rec.markers)  # what RViz shows, every array applied
    assert book_id not in {i for _, i in drawn}
    assert {i for _, i in drawn} == {t["track_id"] for t in docs[-1]["tracking"]["tracks"]}
    db = sqlite3.connect(node["db"])
    status = db.execute("SELECT status FROM hazards WHERE track_id = ?", (book_id,)).fetchone()
    kinds = [k for (k,) in db.execute("SELECT kind FROM events WHERE track_id = ?", (book_id,))]
    db.close()
    assert status == ("cleared",) and kinds[-1] == "cleared"


def test_build_pipeline_applies_the_parameter_overrides_to_the_config(tmp_path: Path) -> None:
    from fallguard.errors import InputError
    from fallguard.ros.node import NodeParams, build_pipeline

    config = tmp_path / "fallguard.toml"
    config.write_text("[naming]\nmax_objects = 3\n[tracking]\nconfirm_after_frames = 2\n")
    rules = tmp_path / "rules.toml"
    rules.write_text("[height]\nmax_bottom_height_m = 0.2\n")
    params = NodeParams(
        config=str(config), rules_file=str(rules), db_path=str(tmp_path / "h.db"), tracking={}
    )
    pipeline, tracking = build_pipeline(params)
    assert pipeline.config.rules_file == str(rules) and pipeline.rules.max_bottom_height_m == 0.2
    assert pipeline.naming.max_objects == 3 and pipeline.config.detector == "nanodet"
    assert tracking.confirm_after_frames == 2 and tracking.db_path == str(tmp_path / "h.db")
    # ~detector reaches the config: the pipeline refuses it when it loads the model.
    with pytest.raises(InputError, match="unknown detector 'yolov9000'"):
        build_pipeline(NodeParams(detector="yolov9000"))
    # ~sensor: the depth camera's preset, checked where it is read.
    pipeline, _ = build_pipeline(NodeParams(sensor="realsense_d4xx", db_path=params.db_path))
    assert pipeline.config.depth.sensor == "realsense_d4xx"
    with pytest.raises(InputError, match="unknown sensor 'd435'"):
        build_pipeline(NodeParams(sensor="d435", db_path=params.db_path))


def test_node_serves_the_foxglove_live_view(node, sim_frames, rospy):
    """``live:=true``: a Foxglove WebSocket client on loopback sees the channels of
    ``fallguard run --live`` and the node's ``~hazards`` documents on the JSON channel."""
    pytest.importorskip("foxglove")
    pytest.importorskip("websocket")
    from std_msgs.msg import String

    from foxglove_client import detections_client

    work, robot = node["work"], node["robot"]
    port = _free_port()
    proc, log_path, log = _launch(
        work,
        "live",
        "node_name:=fallguard_live",
        f"db_path:={work / 'live.db'}",
        "live:=true",
        f"live_port:={port}",
    )
    published: list[dict] = []
    sub = rospy.Subscriber(
        "/fallguard_live/hazards", String, lambda m: published.append(json.loads(m.data))
    )
    client = None
    try:
        _wait_connected(proc, log_path, sub)  # the view starts before the publishers
        assert f"Foxglove live view: open ws://127.0.0.1:{port} in Foxglove" in log_path.read_text()
        client = detections_client(port)
        live: list[dict] = []
        deadline = time.monotonic() + FRAME_TIMEOUT_S
        # The subscription takes effect asynchronously: publish frames until one arrives.
        while not live and time.monotonic() < deadline:
            robot.publish(sim_frames[len(published) % len(sim_frames)])
            live = [json.loads(payload) for _, payload in client.receive(1.0, enough=1)]
        assert live, log_path.read_text()[-3000:]
        # The ROS copy of the last document may trail the live one.
        while any(doc not in published for doc in live) and time.monotonic() < deadline:
            time.sleep(0.05)
        for doc in live:
            assert doc in published  # the very document of ~hazards
            assert doc["hazards"] and doc["tracking"]["world_frame"] == "map"
        assert proc.poll() is None
    finally:
        if client is not None:
            client.close()
        sub.unregister()
        _stop(proc)
        log.close()


def test_unsubscribed_outputs_are_not_built(ros_env, rospy, sim_frames, tmp_path, monkeypatch):
    """In this process, frames handed to the node directly: while nothing subscribes,
    neither the hazards JSON text nor a marker is built; a subscriber that connects is sent
    the whole marker state at once (no frame needed), then the changes, which applied in
    order draw the live tracks; the hazards JSON goes out from then on."""
    from std_msgs.msg import String
    from visualization_msgs.msg import MarkerArray

    from fallguard.output import scene_markers
    from fallguard.ros.node import FallguardNode, NodeParams, build_pipeline

    config = tmp_path / "fallguard.toml"
    config.write_text(CONFIG_TOML)
    # Frames of its own, posed by a TF edge of its own: the test graph's TF never mixes in.
    params = NodeParams(
        color_topic="/gate/color",
        depth_topic="/gate/depth",
        info_topic="/gate/camera_info",
        world_frame="gate_map",
        camera_frame="gate_camera",
        config=str(config),
        db_path=str(tmp_path / "hazards.db"),
    )
    pipeline, tracking = build_pipeline(params)
    fg = FallguardNode(rospy, params, pipeline, tracking)
    built, hazards_sent = [], []
    specs = scene_markers.marker_specs
    monkeypatch.setattr(scene_markers, "marker_specs", lambda *a: built.append(1) or specs(*a))
    publish_hazards = fg.pub_hazards.publish
    monkeypatch.setattr(
        fg.pub_hazards, "publish", lambda m: hazards_sent.append(m) or publish_hazards(m)
    )
    subs = []

    def process(i):
        frame = sim_frames[i % len(sim_frames)]
        stamp = rospy.Time(1_800_000_000 + i)
        fg.tf_buffer.set_transform_static(
            _transform_msg(stamp, "gate_map", "gate_camera", frame.T_world_camera), "test"
        )
        color = _image_msg(stamp, rgb_to_image(frame.color, "bgr8"))
        fg._on_info(_camera_info_msg(color.header, frame.intrinsics))
        fg.process(color, _image_msg(stamp, depth_to_image(frame.depth_m, "16UC1")))

    def wait(ok, what):
        deadline = time.monotonic() + FRAME_TIMEOUT_S
        while not ok():
            assert time.monotonic() < deadline, what
            time.sleep(0.05)

    try:
        for i in range(3):
            process(i)
        assert fg.processed_frames == 3 and len(fg.hazard_map.tracks) > 0
        assert built == [] and hazards_sent == []
        got: list = []
        subs.append(rospy.Subscriber(fg.pub_markers.resolved_name, MarkerArray, got.append))
        subs.append(rospy.Subscriber(fg.pub_hazards.resolved_name, String, lambda m: None))
        wait(lambda: bool(got), "a new subscriber got no markers")
        wait(lambda: fg.pub_hazards.get_num_connections() > 0, "hazards not connected")
        want = {(s.ns, s.id): s for s in specs(fg.hazard_map.tracks)}
        assert got[0].markers[0].action == DELETEALL
        assert set(marker_state(got[:1])) == set(want)
        n_built = len(built)
        for i in range(3, 6):
            process(i)
        assert len(built) - n_built == 3 and len(hazards_sent) == 3
        want = {(s.ns, s.id): s for s in specs(fg.hazard_map.tracks)}
        wait(lambda: set(marker_state(got)) == set(want), "the markers do not draw the tracks")
        time.sleep(0.3)
        for key, m in marker_state(got).items():
            s = want[key]
            assert m.header.frame_id == "gate_map" and m.text == s.text, key
            p = m.pose.position
            moved = np.linalg.norm(np.subtract([p.x, p.y, p.z], s.position_world_m))
            assert moved <= params.markers_min_move_m, key
    finally:
        for sub in subs:
            sub.unregister()
        fg.shutdown()
        for endpoint in (fg.sub_info, fg.sub_color.sub, fg.sub_depth.sub, fg.pub_hazards):
            endpoint.unregister()
        fg.pub_markers.unregister()
        fg.pub_alarms.unregister()
