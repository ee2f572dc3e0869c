"""The ROS 2 node as its own process on a private DDS domain, fed by an rclpy bag player.

Recordings of the paper scene and of random clutter are written with the project's bag
writer (ROS 2 sqlite3 bags, TF included) and played by publishing their CDR bytes as
they are, at 15 Hz with /tf and /tf_static. The node runs ``python -m fallguard.ros2``
with a ``ros__parameters`` YAML. Skips only where the ROS 2 wheels or the generated
messages are missing (``tools/install_ros2.sh``, run by ``make test``, installs them).
"""

from __future__ import annotations

import gc
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from fallguard.geometry import head_camera_pose
from fallguard.ros2.env import Ros2UnavailableError, import_rclpy
from marker_state import DELETEALL, marker_state

pytestmark = pytest.mark.ros2

REPO = Path(__file__).resolve().parents[1]
COLOR, DEPTH, INFO = (
    "/camera/color/image_raw",
    "/camera/aligned_depth_to_color/image_raw",
    "/camera/color/camera_info",
)
BOOK_XY = (1.05, -0.22)  # the paper scene's book: a high-risk hazard on the floor
PLAY_HZ, FLOOD_HZ = 15.0, 30.0
TIMEOUT_S = 60.0
PARAMS_YAML = """
fallguard:
  ros__parameters:
    node.world_frame: map
    # TF published just before an image can reach the node after it on a loaded machine.
    node.tf_timeout_s: 1.0
    node.qos: reliable  # best effort may lose the last image of a recording on a busy machine
    tracking.confirm_after_frames: 2
    pipeline.detector: nanodet
"""

#: A second node, renamed, with the Foxglove live view on (port filled in by the test).
LIVE_PARAMS_YAML = """
fallguard_live:
  ros__parameters:
    node.world_frame: map
    node.tf_timeout_s: 1.0
    node.qos: reliable
    node.live: true
    node.live_port: {port}
"""


#: Fast DDS writers of the test graph (player and node): a sample the transport dropped
#: (a busy reader's shared-memory queue is full of images) is repaired after the next
#: heartbeat; the default period (3 s) would hold the last image or TF of a play that long.
FASTDDS_PROFILE = """<?xml version="1.0" encoding="UTF-8"?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="fallguard_test_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
"""


@pytest.fixture(scope="module")
def rclpy(tmp_path_factory):
    # A private domain, localhost only: parallel runs and other machines never see it.
    os.environ["ROS_DOMAIN_ID"] = str(100 + os.getpid() % 100)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    profile = tmp_path_factory.mktemp("dds") / "fastdds.xml"
    profile.write_text(FASTDDS_PROFILE)
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = os.environ["FASTDDS_DEFAULT_PROFILES_FILE"] = (
        str(profile)
    )
    try:
        mod = import_rclpy()
    except Ros2UnavailableError as exc:
        pytest.skip(str(exc))
    mod.init()
    yield mod
    mod.try_shutdown()


def _bag(path: Path, frames, t0_s: float, rate_hz: float) -> Path:
    from fallguard.io.rosbag_writer import write_frames_bag

    stamps = [t0_s + i / rate_hz for i in range(len(frames))]
    return write_frames_bag(path, frames, stamps, head_camera_pose(1.1, 40.0), fmt="ros2-sqlite3")


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    from fallguard.sim import paper_scene, random_scene, render

    work = tmp_path_factory.mktemp("bags")
    paper = [render(paper_scene(camera_x_m=0.05 * i), seed=i)[0] for i in range(4)]
    clutter = [render(random_scene(seed=7), seed=10 + i)[0] for i in range(3)]
    t0 = 1_800_000_000.0
    return {
        "paper": _bag(work / "paper", paper, t0, PLAY_HZ),
        "clutter": _bag(work / "clutter", clutter, t0 + 10.0, PLAY_HZ),
        # A flood: the paper frames again and again at 30 Hz, new stamps each time.
        "flood": _bag(work / "flood", (paper * 12)[:45], t0 + 20.0, FLOOD_HZ),
        # Each later test plays stamps of its own, so an earlier play's output never counts;
        # the stamps are not in play order, so the node sees time jump back (a replay restart).
        "paper_tf": _bag(work / "paper_tf", paper, t0 + 30.0, PLAY_HZ),
        "paper_enable": _bag(work / "paper_enable", paper, t0 + 40.0, PLAY_HZ),
        "clutter_disabled": _bag(work / "clutter_disabled", clutter, t0 + 50.0, PLAY_HZ),
        "clutter_malformed": _bag(work / "clutter_malformed", clutter, t0 + 60.0, PLAY_HZ),
        "paper_live": _bag(work / "paper_live", paper, t0 + 70.0, PLAY_HZ),
    }


def _expected(bag_stamps: list[tuple[Path, list[float]]]) -> dict[float, dict]:
    """The pipeline's JSON of the given frames (color stamps, s) of each bag, in order.

    One pipeline and one name cache over all of them, as ``fallguard run`` over a
    recording: the floor noise is smoothed over the frames processed (``NoiseEstimator``)
    and a thing named before keeps its labels (``NameCache``), so the frames must be the
    ones the node processed, in its order.
    """
    from fallguard.io.rosbag import RosbagSource
    from fallguard.naming.cache import NameCache
    from fallguard.pipeline import Pipeline, PipelineConfig

    pipeline = Pipeline(PipelineConfig())
    names = NameCache(pipeline.config.naming)
    out = {}
    for bag, stamps in bag_stamps:
        wanted = set(stamps)
        for frame in RosbagSource(bag, world_frame="map"):
            stamp = round(frame.timestamp_s, 4)
            if stamp in wanted:
                out[stamp] = pipeline.process(frame, names=names).to_json()
        assert wanted <= set(out), (bag, sorted(wanted - set(out)))
    return out


class Player:
    """Publishes a ROS 2 bag's messages (their CDR bytes) with the recorded timing, scaled."""

    def __init__(self, rclpy):
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from sensor_msgs.msg import CameraInfo, Image
        from tf2_msgs.msg import TFMessage

        self.node = rclpy.create_node("fallguard_test_player")
        static = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.pubs = {
            COLOR: self.node.create_publisher(Image, COLOR, 10),
            DEPTH: self.node.create_publisher(Image, DEPTH, 10),
            INFO: self.node.create_publisher(CameraInfo, INFO, 10),
            "/tf": self.node.create_publisher(TFMessage, "/tf", 100),
            "/tf_static": self.node.create_publisher(TFMessage, "/tf_static", static),
        }

    def play(self, bag: Path, rate_scale: float = 1.0, skip=(), before_next=None) -> list[float]:
        """Publish in bag order at the bag's pace; returns the color stamps (s).

        ``before_next(stamp_s)`` is called with the previous color stamp before each
        later color image (a lock-step play waits there for the node's output).
        """
        from rosbags.rosbag2 import Reader

        stamps = []
        with Reader(bag) as reader:
            start_wall, start_bag = time.monotonic(), None
            for conn, t_ns, raw in reader.messages():
                if conn.topic in skip:
                    continue
                start_bag = t_ns if start_bag is None else start_bag
                wait = (t_ns - start_bag) * 1e-9 / rate_scale - (time.monotonic() - start_wall)
                if wait > 0:
                    time.sleep(wait)
                if conn.topic == COLOR and stamps and before_next is not None:
                    # Before the image, not after: the TF sample after its stamp comes later.
                    before_next(stamps[-1])
                self.pubs[conn.topic].publish(bytes(raw))
                if conn.topic == COLOR:
                    stamps.append(round(t_ns * 1e-9, 4))
        return stamps


class Outputs:
    """Collects everything the node publishes."""

    def __init__(self, rclpy):
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import OccupancyGrid
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from std_msgs.msg import String
        from vision_msgs.msg import Detection3DArray
        from visualization_msgs.msg import MarkerArray

        self.node = rclpy.create_node("fallguard_test_outputs")
        self.lock = threading.Lock()
        self.got: dict[str, list] = {k: [] for k in ("hazards", "alarms", "markers", "dets")}
        self.got.update(costmap=[], diagnostics=[])
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        for topic, kind, key, qos in (
            ("/fallguard/hazards", String, "hazards", 50),
            ("/fallguard/alarms", String, "alarms", 50),
            ("/fallguard/markers", MarkerArray, "markers", 50),
            ("/fallguard/detections", Detection3DArray, "dets", 50),
            ("/fallguard/hazard_costmap", OccupancyGrid, "costmap", latched),
            ("/diagnostics", DiagnosticArray, "diagnostics", 10),
        ):
            self.node.create_subscription(kind, topic, self._on(key), qos)

    def _on(self, key):
        def cb(msg):
            with self.lock:
                self.got[key].append(json.loads(msg.data) if key in ("hazards", "alarms") else msg)

        return cb

    def docs(self) -> dict[float, dict]:
        with self.lock:
            return {round(d["timestamp_s"], 4): d for d in self.got["hazards"]}

    def diagnostics(self) -> dict[str, str]:
        """The values of the newest /diagnostics message (empty before the first)."""
        with self.lock:
            if not self.got["diagnostics"]:
                return {}
            return {kv.key: kv.value for kv in self.got["diagnostics"][-1].status[0].values}

    def wait_diagnostics(self, ok, timeout_s: float = TIMEOUT_S) -> dict[str, str]:
        """The first diagnostics values (from now on) for which ``ok(values)`` holds."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            values = self.diagnostics()
            if values and ok(values):
                return values
            time.sleep(0.05)
        raise AssertionError(f"diagnostics never satisfied the condition: {self.diagnostics()}")

    def wait_for(self, stamp_s: float, timeout_s: float = TIMEOUT_S) -> dict | None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            doc = self.docs().get(round(stamp_s, 4))
            if doc is not None:
                return doc
            time.sleep(0.05)
        return None


def _start_node(work: Path, name: str, params_yaml: str, *ros_args: str):
    """``python -m fallguard.ros2`` with a ``ros__parameters`` file: (process, log path, log)."""
    params = work / f"{name}.yaml"
    params.write_text(params_yaml)
    log_path = work / f"{name}.log"
    log = log_path.open("w")
    env = {**os.environ, "PYTHONPATH": str(REPO / "src"), "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "fallguard.ros2",
            "--ros-args",
            "--params-file",
            str(params),
            "-p",
            f"node.db_path:={work / f'{name}.db'}",
            *ros_args,
        ],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    return proc, log_path, log


def _stop(proc: subprocess.Popen) -> None:
    """SIGINT the node's process group, then SIGKILL."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)


@pytest.fixture(scope="module")
def graph(rclpy, tmp_path_factory):
    """The node process, the player and the output recorder, spun in a thread."""
    from rclpy.executors import MultiThreadedExecutor

    work = tmp_path_factory.mktemp("node")
    proc, log_path, log = _start_node(work, "node", PARAMS_YAML)
    player, outputs = Player(rclpy), Outputs(rclpy)
    executor = MultiThreadedExecutor()
    executor.add_node(player.node)
    executor.add_node(outputs.node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    deadline = time.monotonic() + TIMEOUT_S
    while player.pubs[COLOR].get_subscription_count() == 0 or "active" not in log_path.read_text():
        if proc.poll() is not None or time.monotonic() > deadline:
            pytest.fail(f"the node did not come up: {log_path.read_text()[-3000:]}")
        time.sleep(0.2)
    time.sleep(0.5)
    yield {"proc": proc, "player": player, "out": outputs, "log": log_path, "work": work}
    _stop(proc)
    executor.shutdown()
    log.close()


def _call(node, kind, name: str, request):
    """Call a service from ``node`` (spun elsewhere); the response."""
    client = node.create_client(kind, name)
    assert client.wait_for_service(timeout_sec=10)
    future = client.call_async(request)
    deadline = time.monotonic() + 20
    while not future.done():
        assert time.monotonic() < deadline, name
        time.sleep(0.05)
    return future.result()


def _change_state(node, target: str, transition: int) -> bool:
    """Trigger a lifecycle transition of the node named ``target``; whether it succeeded."""
    from lifecycle_msgs.srv import ChangeState

    req = ChangeState.Request()
    req.transition.id = transition
    return bool(_call(node, ChangeState, f"{target}/change_state", req).success)


def test_missing_camera_info_is_warned_and_survived(graph, recordings):
    """Before any camera_info: frames are skipped with one warning, the node goes on."""
    graph["player"].play(recordings["clutter"], skip=(INFO,))
    deadline = time.monotonic() + 10
    while "no camera_info received yet" not in graph["log"].read_text():
        assert time.monotonic() < deadline, graph["log"].read_text()[-2000:]
        time.sleep(0.1)
    assert graph["out"].docs() == {} and graph["proc"].poll() is None


def test_the_node_process_is_tuned_once_the_models_are_loaded(graph):
    """``python -m fallguard.ros2`` owns its process: fallguard.runtime.tune_process runs
    at the end of configure (the gc freeze then covers the loaded models)."""
    from fallguard.runtime import HEAP_TOP_PAD_BYTES

    text = graph["log"].read_text()
    found = re.search(r"malloc top pad (\d+) bytes, (\d+) objects frozen for the gc", text)
    assert found is not None, text[-3000:]
    assert text.index("fallguard: configured") < found.start()
    assert int(found[1]) == HEAP_TOP_PAD_BYTES  # glibc: the pad was accepted
    assert int(found[2]) > 10_000  # the modules and models alive then


def test_played_recordings_give_the_hazards_of_fallguard_run(graph, recordings):
    """The node's hazards are those of the pipeline on the frames the node processed.

    The pipeline carries the floor noise and (with the name cache) the names from frame to
    frame, so the expectation is one pipeline and one name cache over exactly the frames
    the node processed, in its order (the node's ``processed_frames`` counter shows that
    none is missing in between), as ``fallguard run`` over them. The paper scene plays at
    15 Hz (the node drops frames); the clutter in lock-step (each image after the node's
    hazards of the one before), so that its third frame reuses the names of the first two.
    """
    out = graph["out"]
    played = []
    for name, before_next in (("paper", None), ("clutter", out.wait_for)):
        stamps = graph["player"].play(recordings[name], before_next=before_next)
        assert out.wait_for(stamps[-1]) is not None, graph["log"].read_text()[-3000:]
        docs = out.docs()
        processed = [s for s in stamps if s in docs]
        assert len(processed) >= len(stamps) // 2, (processed, stamps)
        played.append((recordings[name], processed))
    docs = out.docs()
    order = [s for _, processed in played for s in processed]
    # The node's first frames, and every frame it processed in between is here.
    counters = [docs[s]["node"]["processed_frames"] for s in order]
    assert counters == list(range(1, len(order) + 1)), counters
    expected = _expected(played)
    for s in order:
        got, want = docs[s], expected[s]
        assert got["tracking"]["pose_known"]
        # The same frames (from the same bag and TF) give the same document.
        assert got["hazards"] == want["hazards"], s
        assert got["floor"] == want["floor"] and got["ruled_out"] == want["ruled_out"], s
    # The node's name cache is at work: the third view of a thing reuses its labels.
    clutter = played[1][1]
    assert len(clutter) == 3, clutter
    assert any("name_from_thing" in h["details"] for h in docs[clutter[-1]]["hazards"])


def test_markers_detections_and_costmap_agree_with_the_tf(graph, recordings):
    out = graph["out"]
    stamps = graph["player"].play(recordings["paper_tf"])
    doc = out.wait_for(stamps[-1])
    assert doc is not None
    time.sleep(0.5)
    with out.lock:
        dets = next(
            d
            for d in reversed(out.got["dets"])
            if abs(d.header.stamp.sec + d.header.stamp.nanosec * 1e-9 - stamps[-1]) < 1e-4
        )
        markers = marker_state(out.got["markers"])  # what RViz shows: every array applied
        grid = out.got["costmap"][-1]
        alarms = [a for m in out.got["alarms"] for a in m["alarms"]]
    # The book, where the scene put it in the map (the camera pose came from /tf).
    books = [
        (h, tid)
        for h, tid in zip(doc["hazards"], doc["tracking"]["track_ids"], strict=True)
        if np.hypot(h["position_world"][0] - BOOK_XY[0], h["position_world"][1] - BOOK_XY[1]) < 0.2
    ]
    assert books and books[0][0]["severity"] == "high"
    book, book_id = books[0]
    # Detection3DArray: world frame, class and box centre of each world hazard, id = track.
    assert dets.header.frame_id == "map"
    by_id = {d.id: d for d in dets.detections}
    det = by_id[str(book_id)]
    c = det.bbox.center.position
    np.testing.assert_allclose([c.x, c.y, c.z], book["position_world"], atol=1e-4)  # JSON rounds
    assert det.results[0].hypothesis.class_id == book["category"]
    assert det.results[0].hypothesis.score == pytest.approx(book["score"], abs=1e-3)
    # Markers: a sphere + label per live track, at the track's position (drawn again once
    # it moved more than node.markers_min_move_m, 1 cm; the JSON rounds to 0.1 mm).
    assert all(m.header.frame_id == "map" for m in markers.values())
    spheres = {m.id: m for m in markers.values() if m.type == 2}
    labels = {m.id for m in markers.values() if m.type == 9}
    live = {t["track_id"]: t for t in doc["tracking"]["tracks"]}
    assert set(spheres) == labels == set(live)
    p = spheres[book_id].pose.position
    assert np.linalg.norm(np.subtract([p.x, p.y, p.z], live[book_id]["position_world"])) < 0.0101
    assert (spheres[book_id].color.r, spheres[book_id].color.g) == pytest.approx((1.0, 0.35))
    # Costmap: map frame, lethal at the confirmed book, free far away.
    assert grid.header.frame_id == "map" and grid.info.resolution == pytest.approx(0.05)
    cells = np.asarray(grid.data, np.int8).reshape(grid.info.height, grid.info.width)
    x, y = live[book_id]["position_world"][:2]
    row = int((y - grid.info.origin.position.y) / grid.info.resolution)
    col = int((x - grid.info.origin.position.x) / grid.info.resolution)
    assert cells[row, col] == 100 and cells[0, 0] == 0
    # Alarm once for the book, when confirmed.
    assert [a["kind"] for a in alarms if a["track_id"] == book_id] == ["confirmed"]


def test_a_30hz_flood_is_held_by_dropping(graph, recordings):
    out = graph["out"]
    n_before = len(out.docs())
    stamps = graph["player"].play(recordings["flood"])
    last = out.wait_for(stamps[-1])
    assert last is not None, "the newest frame must be processed"
    time.sleep(0.5)
    docs = out.docs()
    processed = [s for s in stamps if s in docs]
    assert len(docs) - n_before == len(processed) < len(stamps)
    assert last["node"]["dropped_frames"] > 0
    # From receipt to publication, a processed frame waits less than one more frame time
    # (of the pipeline in the node, under the same load): dropped, not queued.
    ratios = [docs[s]["node"]["latency_ms"] / docs[s]["timings_ms"]["total"] for s in processed]
    assert np.median(ratios) < 2.0, ratios


def test_malformed_messages_are_survived(graph, recordings, rclpy):
    from geometry_msgs.msg import TransformStamped
    from sensor_msgs.msg import Image
    from tf2_msgs.msg import TFMessage

    player, out = graph["player"], graph["out"]
    bad_color = Image(encoding="yuv422", height=4, width=4, step=8, data=bytes(32))
    bad_color.header.frame_id = "camera_color_optical_frame"
    bad_color.header.stamp.sec = 1_800_000_100
    short_depth = Image(encoding="16UC1", height=480, width=640, step=1280, data=bytes(100))
    short_depth.header = bad_color.header
    nan_tf = TransformStamped(child_frame_id="base_footprint")
    nan_tf.header.frame_id = "odom"
    nan_tf.transform.translation.x = float("nan")
    player.pubs["/tf"].publish(TFMessage(transforms=[nan_tf]))
    player.pubs[COLOR].publish(bad_color)
    player.pubs[DEPTH].publish(short_depth)
    stamps = player.play(recordings["clutter_malformed"])
    doc = out.wait_for(stamps[-1])
    assert doc is not None and doc["tracking"]["pose_known"]
    log = graph["log"].read_text()
    assert "unsupported color encoding 'yuv422'" in log
    assert "non-finite transform odom->base_footprint" in log
    assert graph["proc"].poll() is None
    # The diagnostics timer runs apart from the callbacks, so the newest message
    # may predate the counted failures: wait for one that has them.
    values = out.wait_diagnostics(
        lambda v: int(v["bad_frames"]) >= 2 and int(v["tf_failures"]) >= 1
    )
    assert values["model_state"] == "loaded"


def test_enable_service_and_clean_lifecycle_shutdown(graph, recordings, rclpy):
    from lifecycle_msgs.msg import Transition
    from std_srvs.srv import SetBool

    node, out = graph["player"].node, graph["out"]

    def call(kind, name, request):
        return _call(node, kind, name, request)

    assert call(SetBool, "/fallguard/enable", SetBool.Request(data=False)).success
    disabled = out.wait_diagnostics(lambda v: v["enabled"] == "false")
    disabled_before = int(disabled["disabled_frames"])
    stamps = graph["player"].play(recordings["clutter_disabled"])
    # Once the node has paired the play's last images, every earlier message of the play
    # has been handled too (or dropped as stale): counted as disabled, never processed.
    done = out.wait_diagnostics(lambda v: abs(float(v["last_pair_stamp_s"]) - stamps[-1]) < 1e-4)
    assert int(done["disabled_frames"]) > disabled_before and done["enabled"] == "false"
    assert not set(stamps) & set(out.docs())
    assert call(SetBool, "/fallguard/enable", SetBool.Request(data=True)).success
    stamps = graph["player"].play(recordings["paper_enable"])
    assert out.wait_for(stamps[-1]) is not None
    for transition in (
        Transition.TRANSITION_DEACTIVATE,
        Transition.TRANSITION_CLEANUP,
        Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
    ):
        assert _change_state(node, "/fallguard", transition), transition
    assert graph["proc"].wait(15) == 0


def test_live_view_serves_the_processed_frames_until_cleanup(graph, recordings, rclpy):
    """``node.live: true`` (from the YAML): a Foxglove WebSocket client on loopback sees the
    channels of ``fallguard run --live`` and the node's ``~/hazards`` documents; nothing
    while inactive; the server is gone after cleanup."""
    pytest.importorskip("foxglove")
    pytest.importorskip("websocket")
    from lifecycle_msgs.msg import Transition
    from std_msgs.msg import String

    from foxglove_client import detections_client, listening

    work, player, out = graph["work"], graph["player"], graph["out"]
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc, log_path, log = _start_node(
        work, "live", LIVE_PARAMS_YAML.format(port=port), "-r", "__node:=fallguard_live"
    )
    published: list[dict] = []
    sub = out.node.create_subscription(
        String, "/fallguard_live/hazards", lambda m: published.append(json.loads(m.data)), 50
    )
    client = None
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while sub.get_publisher_count() == 0 or "active" not in log_path.read_text():
            if proc.poll() is not None or time.monotonic() > deadline:
                pytest.fail(f"the live node did not come up: {log_path.read_text()[-3000:]}")
            time.sleep(0.2)
        assert f"Foxglove live view: open ws://127.0.0.1:{port} in Foxglove" in log_path.read_text()
        client = detections_client(port)
        live: list[dict] = []
        # The subscription takes effect asynchronously: play until a document arrives.
        while not live and time.monotonic() < deadline:
            player.play(recordings["paper_live"])
            live = [json.loads(payload) for _, payload in client.receive(2.0, enough=1)]
        assert live, log_path.read_text()[-3000:]
        # The ROS copy of the last document may trail the live one.
        while any(doc not in published for doc in live) and time.monotonic() < deadline:
            time.sleep(0.05)
        for doc in live:
            assert doc in published  # the very document of ~/hazards
            assert doc["hazards"] and doc["tracking"]["pose_known"]

        node = player.node
        assert _change_state(node, "/fallguard_live", Transition.TRANSITION_DEACTIVATE)
        client.receive(0.5)  # what was sent before the worker stopped
        player.play(recordings["paper_live"])
        assert client.receive(1.5) == []  # inactive: no frames logged
        assert listening(port)  # but the server still runs
        assert _change_state(node, "/fallguard_live", Transition.TRANSITION_CLEANUP)
        # The server stops: its listener closes a moment after (foxglove's own thread).
        stopped_by = time.monotonic() + 5.0
        while listening(port) and time.monotonic() < stopped_by:
            time.sleep(0.01)
        assert not listening(port)
        assert _change_state(node, "/fallguard_live", Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
        assert proc.wait(15) == 0
    finally:
        if client is not None:
            client.close()
        out.node.destroy_subscription(sub)
        _stop(proc)
        log.close()


def test_outputs_nobody_subscribes_to_are_not_built(rclpy, tmp_path, monkeypatch):
    """In process, as ``fallguard bench ros2`` runs it: markers and detections are built
    for every frame while subscribed, for none while not."""
    from rclpy.parameter import Parameter

    from fallguard.bench.ros2 import CASES, WARMUP_FRAMES, _listener, _measure
    from fallguard.output import scene_markers
    from fallguard.ros2.node import FallguardNode
    from fallguard.sim import paper_scene, render

    db = Parameter("node.db_path", value=str(tmp_path / "hazards.db"))
    fg = FallguardNode(rclpy, "fallguard_lazy", parameter_overrides=[db])
    fg.node.trigger_configure()
    fg.node.trigger_activate()
    fg.deactivate()  # no worker: the steps are called here
    built = {"markers": 0, "detections": 0}

    def counting(name):
        build = getattr(fg, name)

        def counted(*args):
            built[name] += 1
            return build(*args)

        return counted

    monkeypatch.setattr(fg, "detections", counting("detections"))
    # The markers are built from their specs (fallguard.output.scene_markers.MarkerStream).
    specs = scene_markers.marker_specs

    def counted_specs(*args):
        built["markers"] += 1
        return specs(*args)

    monkeypatch.setattr(scene_markers, "marker_specs", counted_specs)
    renders = [render(paper_scene(), seed=0)[0]]
    frames = WARMUP_FRAMES + 2
    listener = _listener(rclpy, fg, CASES["no visualization subscribed"])
    try:
        _measure(fg, renders, range(frames))
        assert built == {"markers": 0, "detections": 0} and fg.processed_frames == frames
        listener.destroy_node()
        listener = _listener(rclpy, fg, CASES["every output subscribed"])
        _measure(fg, renders, range(frames, 2 * frames))
        assert built == {"markers": frames, "detections": frames}
    finally:
        listener.destroy_node()
        fg.cleanup()
        fg.node.destroy_node()


def test_markers_go_as_changes_and_a_new_subscriber_gets_the_whole_state(rclpy, tmp_path):
    """In process: the first array a subscriber gets is the whole state, later ones only
    changes, and applied in order they draw the live tracks; a subscriber that joins while
    no frame comes (the node spun, its matched callback) gets the whole state at once."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from visualization_msgs.msg import MarkerArray

    from fallguard.bench.ros2 import _messages
    from fallguard.output.scene_markers import marker_specs
    from fallguard.ros2.node import FallguardNode
    from fallguard.sim import paper_scene, render

    db = Parameter("node.db_path", value=str(tmp_path / "hazards.db"))
    fg = FallguardNode(rclpy, "fallguard_delta", parameter_overrides=[db])
    fg.node.trigger_configure()
    fg.node.trigger_activate()
    fg.deactivate()  # no worker: the frames are processed here
    topic = fg._pubs["markers"].topic_name
    viewer = rclpy.create_node("fallguard_delta_viewers")
    got: dict[str, list] = {"first": [], "late": []}
    lock = threading.Lock()

    def collect(key):
        def cb(msg):
            with lock:
                got[key].append(msg)

        return cb

    viewer.create_subscription(MarkerArray, topic, collect("first"), 50)
    executor = SingleThreadedExecutor()
    executor.add_node(viewer)
    executor.add_node(fg.node)  # the matched callback of ~/markers runs here
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()

    def wait(ok, what):
        deadline = time.monotonic() + TIMEOUT_S
        while True:
            with lock:
                if ok():
                    return
            assert time.monotonic() < deadline, what
            time.sleep(0.05)

    renders = [render(paper_scene(camera_x_m=0.05 * i), seed=i)[0] for i in range(3)]
    try:
        wait(lambda: fg._pubs["markers"].get_subscription_count() == 1, "no match")
        for i in range(8):
            color, depth, info, tf = _messages(renders[i % 3], 1_800_000_000.0 + i / 15.0)
            for ts in tf.transforms:
                ts.header.stamp = color.header.stamp
            fg._on_tf(tf, static=False)
            fg._on_info(info)
            fg.process(time.perf_counter(), color, depth)
        tracks = fg.hazard_map.tracks
        want = {(s.ns, s.id): s for s in marker_specs(tracks)}
        assert len(want) >= 8  # the paper scene's hazards, a sphere and a label each
        # All of them are published before process returns; delivery takes a moment.
        wait(lambda: set(marker_state(got["first"])) == set(want), "state not drawn")
        with lock:
            arrays = list(got["first"])
        # A subscriber before the first frame: one (empty) whole array when it matched,
        # one with the first frame, then only changes within this 0.5 s of image time.
        wholes = [i for i, a in enumerate(arrays) if a.markers[0].action == DELETEALL]
        assert wholes[-1] == len(wholes) - 1 and len(wholes) <= 2, wholes
        assert all(m.action != DELETEALL for a in arrays[len(wholes) :] for m in a.markers)
        assert len(arrays) - len(wholes) < 7  # frames that changed nothing sent nothing
        for key, m in marker_state(arrays).items():
            s = want[key]
            assert (m.text, m.color.a) == (s.text, pytest.approx(s.rgba[3])), key
            p = m.pose.position
            assert np.linalg.norm(np.subtract([p.x, p.y, p.z], s.position_world_m)) <= 0.01
        # A late subscriber, no frame coming: the whole state from the matched callback.
        viewer.create_subscription(MarkerArray, topic, collect("late"), 50)
        wait(lambda: bool(got["late"]), "a late subscriber got nothing")
        with lock:
            late = got["late"][0]
        assert late.markers[0].action == DELETEALL
        drawn = marker_state([late])
        assert set(drawn) == set(want)
        for key, m in drawn.items():
            p = m.pose.position
            assert (p.x, p.y, p.z) == pytest.approx(want[key].position_world_m, abs=1e-9)
    finally:
        executor.shutdown()
        spinner.join(timeout=5.0)
        viewer.destroy_node()
        fg.cleanup()
        fg.node.destroy_node()


@pytest.mark.parametrize("tune", [False, True], ids=["library", "owns the process"])
def test_configure_tunes_the_process_only_when_asked(rclpy, tmp_path, monkeypatch, tune):
    """``tune_process=True`` (what main builds): tuned after the pipeline is built, at each
    configure; a node built into another application leaves the process alone."""
    from rclpy.lifecycle import TransitionCallbackReturn
    from rclpy.parameter import Parameter

    import fallguard.pipeline
    import fallguard.runtime
    from fallguard.ros2.node import FallguardNode

    calls: list[str] = []
    real_init = fallguard.pipeline.Pipeline.__init__

    def pipeline_init(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        calls.append("pipeline")

    def tune_process(**_):
        calls.append("tune")
        return fallguard.runtime.ProcessTuning(heap_pad_bytes=0, frozen_objects=0)

    monkeypatch.setattr(fallguard.pipeline.Pipeline, "__init__", pipeline_init)
    monkeypatch.setattr(fallguard.runtime, "tune_process", tune_process)
    db = Parameter("node.db_path", value=str(tmp_path / "hazards.db"))
    fg = FallguardNode(
        rclpy, f"fallguard_tune_{int(tune)}", tune_process=tune, parameter_overrides=[db]
    )
    try:
        for _ in range(2):  # configure, cleanup, configure again: the new models too
            assert fg.node.trigger_configure() == TransitionCallbackReturn.SUCCESS
            gc.freeze()  # as the real tune_process: the cleanup unfreezes when tuning
            assert fg.node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
            assert (gc.get_freeze_count() == 0) == tune
            gc.unfreeze()
        assert calls == ["pipeline", "tune"] * 2 if tune else ["pipeline"] * 2
    finally:
        fg.cleanup()
        fg.node.destroy_node()
