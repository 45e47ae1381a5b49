"""The topic/bag stand-in tools and retarget_ros.bagio, across real processes.

Domain id 64, discovery LOCALHOST. Synchronisation by graph matching
(``get_subscription_count``), acknowledgements (``wait_for_all_acked``) and message arrival,
never by fixed sleeps. Runtime about 20 s.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import yaml

from retarget_ros import bagio
from retarget_ros.errors import InputError
from retarget_ros.ros_env import apply_ros_environment, ros_environment

DOMAIN = 64
ROOT = Path(__file__).resolve().parent.parent
N = 200


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------

def tool_env() -> dict:
    env = ros_environment(DOMAIN)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
    return env


def start_tool(group: str, *args: str) -> subprocess.Popen:
    env = tool_env()
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["ROS_DOMAIN_ID"] == str(DOMAIN)
    return subprocess.Popen([sys.executable, "-m", f"retarget_ros.tools.{group}", *args],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def finish(proc: subprocess.Popen, timeout: float = 30.0) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"{proc.args} did not finish in {timeout} s\nstdout:\n{out}\nstderr:\n{err}")
    return proc.returncode, out, err


def wait_until(predicate, timeout: float, what: str, step: float = 0.02) -> None:
    end = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > end:
            pytest.fail(f"timed out after {timeout} s waiting for {what}")
        time.sleep(step)


# --------------------------------------------------------------------------------------------
# ROS in the test process: one private context, spun in a thread
# --------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def ros():
    env = apply_ros_environment(DOMAIN)
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["ROS_DOMAIN_ID"] == str(DOMAIN)
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=DOMAIN, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("test_tools", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    stop = threading.Event()

    def spin():
        while not stop.is_set() and ctx.ok():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    yield node
    stop.set()
    thread.join(timeout=2)
    executor.shutdown(timeout_sec=1)
    node.destroy_node()
    ctx.try_shutdown()


def test_environment_is_localhost_only():
    env = tool_env()
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["ROS_DOMAIN_ID"] == str(DOMAIN)
    assert "ROS_LOCALHOST_ONLY" not in env


def mocap_frame(i: int):
    from geometry_msgs.msg import Point
    from retarget_msgs.msg import ForcePlate, MocapFrame

    msg = MocapFrame(clip_id="walk_01", frame_index=i, kind="markers",
                     point_names=["LASI", "RASI", "C7"],
                     points=[Point(x=0.125, y=0.25, z=0.9 + i * 1e-3),
                             Point(x=-0.125, y=0.25, z=float("nan")),
                             Point(x=0.0, y=0.1, z=1.4)],
                     plates=[ForcePlate(name="plate1", loaded=True)])
    msg.header.frame_id = "world"
    msg.header.stamp.sec, msg.header.stamp.nanosec = 100 + i // 100, (i % 100) * 10_000_000
    msg.plates[0].force.z = 700.5
    msg.plates[0].center_of_pressure.x = 0.03
    msg.net_center_of_pressure.x = 0.03
    return msg


# --------------------------------------------------------------------------------------------
# topic echo / list / info
# --------------------------------------------------------------------------------------------

def test_topic_echo_list_info_custom_types(ros):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from retarget_msgs.msg import ClipInfo, MocapFrame

    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    frames = ros.create_publisher(MocapFrame, "/rt_test/mocap", 10)
    clip = ros.create_publisher(ClipInfo, "/rt_test/clip_info", latched)
    clip.publish(ClipInfo(clip_id="walk_01", source_file="walk_01.c3d", terms="CC BY 4.0",
                          frame_rate_hz=120.0, frame_count=240, subject_mass_kg=float("nan"),
                          subject_height_m=1.75, has_force_plates=True,
                          point_names=["LASI", "RASI"], bone_parent=[0], bone_child=[1]))
    count = [0]

    def tick():
        frames.publish(mocap_frame(count[0]))
        count[0] += 1

    timer = ros.create_timer(0.05, tick)
    try:
        procs = {
            "mocap": start_tool("topic", "echo", "/rt_test/mocap", "--once", "--timeout", "20"),
            "clip": start_tool("topic", "echo", "rt_test/clip_info", "--once", "--timeout", "20"),
            "field": start_tool("topic", "echo", "/rt_test/mocap", "-n", "2", "--field",
                                "plates.0.force.z", "--timeout", "20"),
            "list": start_tool("topic", "list", "-t", "--spin-time", "2.5"),
            "info": start_tool("topic", "info", "/rt_test/clip_info", "--timeout", "15"),
            "hz": start_tool("topic", "hz", "/rt_test/mocap", "-n", "15", "--timeout", "20"),
        }
        results = {name: finish(p, 40) for name, p in procs.items()}
    finally:
        ros.destroy_timer(timer)
    for name, (rc, out, err) in results.items():
        assert rc == 0, f"{name}: rc={rc}\n{out}\n{err}"
        assert "Traceback" not in err, err

    rc, out, err = results["mocap"]
    docs = [d for d in yaml.safe_load_all(out) if d is not None]
    assert len(docs) == 1
    msg = docs[0]
    assert msg["clip_id"] == "walk_01" and msg["kind"] == "markers"
    assert msg["header"]["frame_id"] == "world"
    assert msg["point_names"] == ["LASI", "RASI", "C7"]
    assert msg["points"][0]["x"] == 0.125 and msg["points"][2]["z"] == 1.4
    assert math.isnan(msg["points"][1]["z"]) and "z: .nan" in out
    assert msg["plates"][0]["name"] == "plate1" and msg["plates"][0]["force"]["z"] == 700.5
    assert msg["plates"][0]["loaded"] is True
    assert out.rstrip().endswith("---")

    rc, out, err = results["clip"]  # transient-local: published before echo started
    msg = next(d for d in yaml.safe_load_all(out) if d is not None)
    assert msg["source_file"] == "walk_01.c3d" and msg["terms"] == "CC BY 4.0"
    assert msg["frame_count"] == 240 and msg["frame_rate_hz"] == 120.0
    assert math.isnan(msg["subject_mass_kg"]) and msg["subject_height_m"] == 1.75
    assert msg["bone_parent"] == [0] and msg["point_names"] == ["LASI", "RASI"]

    rc, out, err = results["field"]
    assert [d for d in yaml.safe_load_all(out) if d is not None] == [700.5, 700.5]

    rc, out, err = results["list"]
    lines = out.splitlines()
    assert "/rt_test/mocap [retarget_msgs/msg/MocapFrame]" in lines
    assert "/rt_test/clip_info [retarget_msgs/msg/ClipInfo]" in lines

    rc, out, err = results["info"]
    assert "Type: retarget_msgs/msg/ClipInfo" in out
    assert "Publisher count: 1" in out and "Node name: test_tools" in out
    assert "Durability: TRANSIENT_LOCAL" in out and "Reliability: RELIABLE" in out

    rc, out, err = results["hz"]
    rate = float(out.strip().splitlines()[-2].split(":")[1])
    assert 10 < rate < 30, out  # published at 20 Hz
    assert "window: 15" in out

    ros.destroy_publisher(frames)
    ros.destroy_publisher(clip)


def test_record_topics_library(ros, tmp_path):
    """record_topics() on an existing node (as the orchestrator uses it), then read_bag."""
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from retarget_ros.tools.bag import record_topics

    pub = ros.create_publisher(JointState, "/rt_test/lib_joints",
                               QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    writer = bagio.BagWriter(tmp_path / "lib", metadata={"subject": "synthetic"}).open()
    recorder = record_topics(ros, writer, ["/rt_test/lib_joints", "/rt_test/never"])
    try:
        wait_until(lambda: pub.get_subscription_count() >= 1, 10, "the recorder to subscribe")
        assert recorder.subscribed == {"/rt_test/lib_joints": "sensor_msgs/msg/JointState"}
        assert recorder.missing == ["/rt_test/never"]
        for i in range(50):
            pub.publish(joint_state(i))
        assert pub.wait_for_all_acked(Duration(seconds=5))
        wait_until(lambda: recorder.counts.get("/rt_test/lib_joints") == 50, 5, "50 messages")
    finally:
        recorder.stop()
        writer.close()
        ros.destroy_publisher(pub)
    rows = list(bagio.read_bag(tmp_path / "lib"))
    assert len(rows) == 50 and rows[0][:2] == ("/rt_test/lib_joints", "sensor_msgs/msg/JointState")
    stamps = [r[2] for r in rows]
    assert stamps == sorted(stamps) and abs(stamps[0] - time.time_ns()) < 60e9  # receive times
    assert bagio.bag_summary(tmp_path / "lib")["metadata"] == {"subject": "synthetic"}


def test_topic_echo_without_publisher_times_out_cleanly():
    rc, _out, err = finish(start_tool("topic", "echo", "/rt_test/nobody", "--timeout", "0.5"))
    assert rc == 1 and "no publisher on /rt_test/nobody" in err and "Traceback" not in err


# --------------------------------------------------------------------------------------------
# bag record -> info -> play
# --------------------------------------------------------------------------------------------

def joint_state(i: int):
    from sensor_msgs.msg import JointState

    msg = JointState(name=[f"j{k}" for k in range(6)],
                     position=[i * 0.01 + k for k in range(6)],
                     velocity=[float(k) for k in range(6)])
    msg.header.stamp.sec, msg.header.stamp.nanosec = 100 + i // 100, (i % 100) * 10_000_000
    return msg


def test_bag_record_info_play_no_loss(ros, tmp_path):
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rclpy.serialization import deserialize_message
    from retarget_msgs.msg import MocapFrame
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from retarget_ros.tools.topic import message_to_yaml

    topics = {"/rt_test/joints": JointState, "/rt_test/frames": MocapFrame}
    rec_named = tmp_path / "named"
    rec_all = tmp_path / "all"
    recorders = [
        start_tool("bag", "record", "-o", str(rec_named), *topics),
        start_tool("bag", "record", "-o", str(rec_all), "-a", "--storage", "sqlite3",
                   "--metadata", "source_file=walk_01.c3d", "--metadata", "terms=CC BY 4.0"),
    ]
    reliable = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {t: ros.create_publisher(cls, t, reliable) for t, cls in topics.items()}
    sent = {t: [] for t in topics}
    try:
        wait_until(lambda: all(p.get_subscription_count() >= 2 for p in pubs.values()), 20,
                   "both recorders to subscribe")
        t0 = time.monotonic()
        for i in range(N):  # 100 Hz, paced by the wall clock
            for topic, msg in (("/rt_test/joints", joint_state(i)),
                               ("/rt_test/frames", mocap_frame(i))):
                pubs[topic].publish(msg)
                sent[topic].append(msg)
            delay = t0 + (i + 1) * 0.01 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        for p in pubs.values():
            assert p.wait_for_all_acked(Duration(seconds=10))
    finally:
        for proc in recorders:
            proc.send_signal(signal.SIGINT)
        results = [finish(proc, 20) for proc in recorders]
        for p in pubs.values():
            ros.destroy_publisher(p)
    for rc, out, err in results:
        assert rc == 0, f"rc={rc}\n{out}\n{err}"
        assert "Traceback" not in err, err
        for topic in topics:
            assert f"  {topic}: {N}" in out, out

    # bag info (CLI) on both bags
    for bag, storage in ((rec_named, "mcap"), (rec_all, "sqlite3")):
        rc, out, err = finish(start_tool("bag", "info", str(bag), "--yaml"))
        assert rc == 0, err
        info = yaml.safe_load(out)
        assert info["storage"] == storage
        for topic, cls in topics.items():
            entry = info["topics"][topic]
            assert entry["count"] == N
            assert entry["type"] == {"JointState": "sensor_msgs/msg/JointState",
                                     "MocapFrame": "retarget_msgs/msg/MocapFrame"}[cls.__name__]
            assert 50 < entry["frequency_hz"] < 150
            assert entry["qos"][0]["reliability"] == "RELIABLE"
    assert bagio.bag_summary(rec_all)["metadata"] == {"source_file": "walk_01.c3d",
                                                       "terms": "CC BY 4.0"}
    rc, out, err = finish(start_tool("bag", "info", str(rec_named)))
    assert rc == 0 and "Topic: /rt_test/frames | Type: retarget_msgs/msg/MocapFrame | " \
        f"Count: {N}" in out

    summary = bagio.bag_summary(rec_named)
    bag_raw = {t: [] for t in topics}
    for topic, _typ, _stamp, raw in bagio.read_bag(rec_named):
        bag_raw[topic].append(raw)

    # bag play (CLI) into subscribers here: every message, identical content, paced, /clock
    received = {t: [] for t in topics}
    stamps = {t: [] for t in topics}
    clocks = []
    subs = []
    for topic, cls in topics.items():
        def on_raw(data, info, topic=topic):
            received[topic].append(data)
            stamps[topic].append(time.monotonic())
        subs.append(ros.create_subscription(cls, topic, on_raw,
                                            QoSProfile(depth=1000,
                                                       reliability=ReliabilityPolicy.RELIABLE),
                                            raw=True))
    subs.append(ros.create_subscription(Clock, "/clock", clocks.append, 100))
    try:
        player = start_tool("bag", "play", str(rec_named), "--rate", "2", "--clock",
                            "--wait-for-subscribers", "15")
        wait_until(lambda: all(len(v) >= N for v in received.values()) or player.poll() is not None,
                   40, "the played messages")
        rc, out, err = finish(player, 20)
        wait_until(lambda: all(len(v) >= N for v in received.values()), 5, "the last messages")
    finally:
        for sub in subs:
            ros.destroy_subscription(sub)
    assert rc == 0, f"{out}\n{err}"
    assert f"Played {2 * N} messages" in out, out
    for topic, cls in topics.items():
        assert len(received[topic]) == N, topic
        # The player sends the recorded wire bytes unchanged ...
        assert [bytes(raw) for raw in received[topic]] == bag_raw[topic], topic
        # ... and their content is what was published. (Not compared as bytes: rclpy's
        # serialize_message leaves padding uninitialised; not with ==: NaN != NaN.)
        got = [deserialize_message(bytes(raw), cls) for raw in received[topic]]
        assert [message_to_yaml(m, None) for m in got] == \
            [message_to_yaml(m, None) for m in sent[topic]], topic
        span = stamps[topic][-1] - stamps[topic][0]
        assert 0.5 < span < 3.0, f"{topic}: {N} messages at rate 2 took {span:.2f} s"
    assert len(clocks) > 20
    clock_ns = [c.clock.sec * 1_000_000_000 + c.clock.nanosec for c in clocks]
    assert all(summary["start_ns"] <= t <= summary["end_ns"] for t in clock_ns)
    assert clock_ns == sorted(clock_ns)


# --------------------------------------------------------------------------------------------
# bagio without ROS
# --------------------------------------------------------------------------------------------

def _cdr(msg) -> bytes:
    from rclpy.serialization import serialize_message

    return serialize_message(msg)


def _write_bag(path: Path, storage: str = "mcap", n: int = 50) -> list[bytes]:
    raws = [_cdr(mocap_frame(i)) for i in range(n)]
    with bagio.BagWriter(path, storage=storage,
                         metadata={"source_file": "walk_01.c3d", "terms": "CC BY 4.0",
                                   "subject": {"mass_kg": 70.5}}) as bag:
        bag.add_topic("/mocap/frames", "retarget_msgs/msg/MocapFrame",
                      [{"reliability": "RELIABLE", "durability": "VOLATILE", "depth": 10}])
        for i, raw in enumerate(raws):
            bag.write("/mocap/frames", 1_000_000_000 + i * 10_000_000, raw)
    return raws


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bagwriter_roundtrip(tmp_path, storage):
    raws = _write_bag(tmp_path / "bag", storage)
    got = list(bagio.read_bag(tmp_path / "bag"))
    assert [r[3] for r in got] == raws
    assert {(r[0], r[1]) for r in got} == {("/mocap/frames", "retarget_msgs/msg/MocapFrame")}
    assert [r[2] for r in got] == [1_000_000_000 + i * 10_000_000 for i in range(len(raws))]
    s = bagio.bag_summary(tmp_path / "bag")
    assert s["storage"] == storage and s["message_count"] == 50
    assert s["duration_s"] == pytest.approx(0.49)
    assert s["topics"]["/mocap/frames"]["frequency_hz"] == pytest.approx(100.0)
    assert s["metadata"]["source_file"] == "walk_01.c3d"
    assert yaml.safe_load(s["metadata"]["subject"]) == {"mass_kg": 70.5}
    obj = bagio.deserialize(got[0][3], "retarget_msgs/msg/MocapFrame")
    assert obj.point_names == ["LASI", "RASI", "C7"] and obj.plates[0].force.z == 700.5
    if storage == "mcap":  # a bare .mcap file reads too
        assert len(list(bagio.read_bag(tmp_path / "bag" / "bag.mcap"))) == 50
    with pytest.raises(InputError, match="topic.*not in bag.*/mocap/frames"):
        bagio.read_bag(tmp_path / "bag", topics=["/nope"])


def test_typestore_matches_rosidl_hashes():
    import json

    store = bagio.typestore()
    defs = bagio.custom_msg_definitions()
    names = [name for name, _ in defs]
    assert names.index("retarget_msgs/msg/ForcePlate") < names.index("retarget_msgs/msg/MocapFrame")
    assert names.index("retarget_msgs/msg/Footprint") < names.index("retarget_msgs/msg/RobotMotion")
    share = Path(sys.prefix) / "share" / "retarget_msgs" / "msg"
    checked = 0
    for js in sorted(share.glob("*.json")):
        entry = json.loads(js.read_text())["type_hashes"][0]
        assert store.hash_rihs01(entry["type_name"]) == entry["hash_string"], entry["type_name"]
        checked += 1
    assert checked == 7


def test_bad_bags_name_the_file(tmp_path):
    raws = _write_bag(tmp_path / "good")
    data = (tmp_path / "good" / "good.mcap").read_bytes()

    (tmp_path / "emptydir").mkdir()
    (tmp_path / "random.mcap").write_bytes(os.urandom(4096))
    (tmp_path / "truncated.mcap").write_bytes(data[: len(data) // 2])
    (tmp_path / "zero.mcap").write_bytes(b"")
    (tmp_path / "notes.txt").write_text("hello")
    trunc_dir = tmp_path / "trunc_dir"
    _write_bag(trunc_dir)
    (trunc_dir / "trunc_dir.mcap").write_bytes(data[: len(data) - 100])
    sq = tmp_path / "sq"
    _write_bag(sq, "sqlite3")
    (sq / "sq.db3").write_bytes(os.urandom(2048))
    with bagio.BagWriter(tmp_path / "nomsgs") as bag:
        bag.add_topic("/a", "std_msgs/msg/String")

    cases = {
        tmp_path / "missing": "not found",
        tmp_path / "emptydir": "no metadata.yaml",
        tmp_path / "random.mcap": "corrupt MCAP",
        tmp_path / "truncated.mcap": "truncated MCAP",
        tmp_path / "zero.mcap": "empty",
        tmp_path / "notes.txt": "not a bag",
        trunc_dir: "truncated MCAP",
        sq: "corrupt or truncated SQLite3",
        tmp_path / "nomsgs": "empty bag",
    }
    for path, problem in cases.items():
        for func in (bagio.read_bag, bagio.bag_summary):
            with pytest.raises(InputError) as err:
                func(path)
            assert problem in str(err.value), (path, str(err.value))
            assert path.name in str(err.value) and str(err.value.source).startswith(str(path))
    with pytest.raises(InputError, match="unknown message type 'foo/msg/Bar'"):
        with bagio.BagWriter(tmp_path / "unknown") as bag:
            bag.add_topic("/a", "foo/msg/Bar")
    with pytest.raises(InputError, match="already exists"):
        bagio.BagWriter(tmp_path / "good").open()
    assert len(raws) == 50

    # the CLI: one line naming the file, exit 1, no traceback
    rc, _out, err = finish(start_tool("bag", "info", str(tmp_path / "truncated.mcap")))
    assert rc == 1 and "truncated.mcap" in err and "Traceback" not in err


def test_yaml_rendering_truncates_and_parses():
    from sensor_msgs.msg import JointState

    from retarget_ros.tools.topic import get_field, message_to_yaml

    msg = JointState(name=[f"j{k}" for k in range(40)], position=[k * 0.5 for k in range(40)],
                     velocity=[float("nan"), float("inf"), -float("inf"), 1e-7])
    text = message_to_yaml(msg, truncate=16)
    assert "position: [0.0, 0.5, " in text and "# 40 items" in text
    doc = yaml.safe_load(text)
    assert doc["position"][:16] == [k * 0.5 for k in range(16)] and doc["position"][16] == "..."
    assert len(doc["name"]) == 17 and doc["name"][-1] == "..."
    assert math.isnan(doc["velocity"][0]) and doc["velocity"][1:] == [math.inf, -math.inf, 1e-7]
    assert doc["effort"] == []
    full = yaml.safe_load(message_to_yaml(msg, truncate=None))
    assert full["position"] == [k * 0.5 for k in range(40)] and len(full["name"]) == 40

    frame = mocap_frame(3)
    assert get_field(frame, "points.1.x") == -0.125 and get_field(frame, "plates[0].name") == "plate1"
    assert yaml.safe_load(message_to_yaml(get_field(frame, "point_names"))) == ["LASI", "RASI", "C7"]
    with pytest.raises(InputError, match="no 'nope'"):
        get_field(frame, "header.nope")
    with pytest.raises(InputError, match="out of range"):
        get_field(frame, "points.7")
