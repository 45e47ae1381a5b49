"""Bad input across the graph, in one place: every case gets a clear error that names the
problem, and what is running keeps running."""

from __future__ import annotations

import math
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from retarget_msgs.msg import ClipInfo, MocapFrame
from retarget_msgs.srv import MapDynamic
from std_msgs.msg import String

from conftest import synthetic_motion
from retarget_ros.graph_spec import graph_nodes
from retarget_ros.orchestrator import Graph, NodeDied
from retarget_ros.ros.messages import clip_info_msg, mocap_frame_msgs, robot_motion_msg
from retarget_ros.ros.qos import LATCHED, STREAM
from ros_helpers import RosProbe, wait_for_line

REPO = Path(__file__).resolve().parent.parent


def _cli(args, env):
    return subprocess.run([sys.executable, "-m", "retarget_ros.cli", *args], env=env, capture_output=True, text=True,
                          timeout=120)


# --- files and bags --------------------------------------------------------------------------

def test_import_wrong_units_is_one_clear_line(data_dir, tmp_path, ros_env):
    res = _cli(["import", str(data_dir / "forceplates" / "FunctionalWalk.c3d"), "--units", "m", "-o", str(tmp_path / "b")],
               ros_env)
    assert res.returncode == 2
    assert res.stderr.startswith("error: ") and "FunctionalWalk.c3d" in res.stderr
    assert "units" in res.stderr.lower()
    assert "Traceback" not in res.stderr


def test_import_corrupt_file_is_named(tmp_path, ros_env):
    bad = tmp_path / "broken.c3d"
    bad.write_bytes(b"\x02P" + bytes(range(256)) * 4)
    res = _cli(["import", str(bad), "-o", str(tmp_path / "b")], ros_env)
    assert res.returncode == 2 and "broken.c3d" in res.stderr and "Traceback" not in res.stderr


def _truncate_bag(src: Path, dst: Path) -> Path:
    import shutil

    shutil.copytree(src, dst)
    mcap = next(dst.glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 3])
    return dst


def test_player_with_truncated_bag_dies_with_named_error(synthetic_bag, tmp_path, domain_id):
    bad = _truncate_bag(synthetic_bag, tmp_path / "truncated")
    nodes = graph_nodes(["mocap_player", "dynamic_mapping_service"], source=str(bad))
    graph = Graph(nodes, domain_id=domain_id, echo_logs=False)
    graph.start()
    try:
        with pytest.raises(NodeDied) as info:
            graph.wait(timeout=60)
        assert info.value.name == "mocap_player" and info.value.code == 2
        log = "\n".join(graph.logs["mocap_player"])
        assert "error:" in log and "truncated" in log
        assert "Traceback" not in log
        assert graph.alive()["dynamic_mapping_service"], "the other node must not be taken down by bad input"
    finally:
        graph.stop()


def test_player_with_empty_bag_folder(tmp_path, domain_id):
    empty = tmp_path / "empty_bag"
    empty.mkdir()
    graph = Graph(graph_nodes(["mocap_player"], source=str(empty)), domain_id=domain_id, echo_logs=False)
    graph.start()
    try:
        with pytest.raises(NodeDied):
            graph.wait(timeout=60)
        log = "\n".join(graph.logs["mocap_player"])
        assert "empty_bag" in log and "error:" in log and "Traceback" not in log
    finally:
        graph.stop()


@pytest.mark.parametrize("name,content,expected", [
    ("corrupt.c3d", b"\x02P" + bytes(range(256)) * 8, "corrupt.c3d"),
    ("take.xyz", b"hello", "take.xyz"),
    ("fake_bag.mcap", bytes(range(256)) * 8, "fake_bag.mcap"),
])
def test_player_with_bad_source_names_it_and_others_keep_running(tmp_path, domain_id, name, content, expected):
    bad = tmp_path / name
    bad.write_bytes(content)
    graph = Graph(graph_nodes(["mocap_player", "dynamic_mapping_service"], source=str(bad)), domain_id=domain_id,
                  echo_logs=False)
    graph.start()
    try:
        with pytest.raises(NodeDied) as info:
            graph.wait(timeout=60)
        assert info.value.name == "mocap_player"
        log = "\n".join(graph.logs["mocap_player"])
        assert "error:" in log and expected in log and "Traceback" not in log, log
        assert graph.alive()["dynamic_mapping_service"]
    finally:
        graph.stop()


def test_fit_human_needs_force_plates(data_dir, tmp_path, ros_env):
    res = _cli(["fit-human", str(data_dir / "dance" / "cmu_60_01_salsa.bvh"), "-o", str(tmp_path / "x.yaml")], ros_env)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "force plate" in res.stderr.lower(), res.stderr


# --- the service -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def sway_msg():
    from retarget_ros.perform import synthetic_sway_motion
    from retarget_ros.robot_model import RobotModel

    motion = synthetic_sway_motion(RobotModel.load("g1"), duration_s=2.0)
    motion.clip = "sway"
    return motion


def test_service_rejects_bad_requests_and_keeps_serving(sway_msg, domain_id):
    graph = Graph(graph_nodes(["dynamic_mapping_service"]), domain_id=domain_id, echo_logs=False)
    probe = RosProbe(domain_id)
    try:
        graph.start()
        graph.wait_ready(timeout=60)

        def ask(mutate):
            req = MapDynamic.Request(motion=robot_motion_msg(sway_msg))
            mutate(req)
            return probe.call(MapDynamic, "/map_dynamic", req)

        cases = {
            "mismatched arrays": (lambda r: r.motion.pelvis.pop(), "pelvis has"),
            "mismatched optional array": (lambda r: setattr(r.motion, "com_desired", list(r.motion.zmp_desired)[:3]),
                                          "com_desired has 3 frames"),
            "NaN joint": (lambda r: r.motion.joints.points[7].positions.__setitem__(0, math.nan), "frame 7"),
            "unknown joint": (lambda r: r.motion.joints.joint_names.__setitem__(0, "tail_joint"), "tail_joint"),
            "too few frames": (lambda r: _keep_frames(r.motion, 3), "too few frames"),
            "other robot": (lambda r: setattr(r.motion, "robot", "talos"), "talos"),
            "bad method": (lambda r: setattr(r, "zmp_method", "magic"), "zmp_method"),
        }
        for name, (mutate, expected) in cases.items():
            resp = ask(mutate)
            assert resp.status == MapDynamic.Response.STATUS_INVALID_REQUEST, name
            assert expected in resp.message, f"{name}: {resp.message}"
        resp = ask(lambda r: None)
        assert resp.status in (MapDynamic.Response.STATUS_OK, MapDynamic.Response.STATUS_NOT_CONVERGED), resp.message
        assert len(resp.motion.com) == len(resp.motion.com_desired) == sway_msg.frame_count
        assert all(graph.alive().values())
    finally:
        probe.close()
        graph.stop()


def _keep_frames(msg, n):
    for field in ("pelvis", "left_foot", "right_foot", "zmp_desired", "actor_pelvis_scaled", "com", "com_desired",
                  "zmp_planned"):
        setattr(msg, field, list(getattr(msg, field))[:n])
    msg.joints.points = msg.joints.points[:n]
    msg.support = bytes(msg.support)[:n]


# --- streams with bad content ------------------------------------------------------------------

def test_estimator_and_mapper_survive_unknown_markers_and_flight(domain_id):
    """Frames whose markers no known set matches, then a clip with a flight phase: both nodes
    say what is wrong (the mapper on /pipeline/metrics) and keep running."""
    graph = Graph(graph_nodes(["human_zmp_estimator", "kinematic_mapper"]), domain_id=domain_id, echo_logs=False)
    probe = RosProbe(domain_id)
    try:
        graph.start()
        graph.wait_ready(timeout=60)
        clip_pub = probe.node.create_publisher(ClipInfo, "/mocap/clip", LATCHED)
        frame_pub = probe.node.create_publisher(MocapFrame, "/mocap/frames", STREAM)
        results, got = probe.collect(String, "/pipeline/metrics", LATCHED,
                                     until=lambda ms: any(_is_mapper_report(m) for m in ms))
        motion = synthetic_motion(frames=60)
        _wait_matched(frame_pub, 2)
        clip_pub.publish(clip_info_msg(motion, "unknown_markers", ClipInfo.EVENT_START))
        for f in mocap_frame_msgs(motion, "unknown_markers"):
            frame_pub.publish(f)
        clip_pub.publish(clip_info_msg(motion, "unknown_markers", ClipInfo.EVENT_END))
        assert got.wait(30), "the mapper said nothing about the bad clip"
        text = next(m.data for m in results if _is_mapper_report(m))
        assert "error" in text and ("marker" in text.lower() or "landmark" in text.lower())
        assert all(graph.alive().values())
        assert wait_for_line(graph.logs["human_zmp_estimator"], "clip 'unknown_markers'", 20)

        # A real dance with a 0.3 s jump pasted in: a flight phase, which the method excludes.
        from retarget_ros.ros.clip_source import load_clip

        info, frames = load_clip(REPO / "bags" / "cmu_05_02_modern_dance")
        frames = frames[:300]
        for f in frames[120:156]:
            for p in f.points:
                p.z += 0.3
        info.clip_id, info.frame_count = "jump", len(frames)
        # its own subscription's list: the first one's callback may not have run yet when this fires
        jump_results, got_jump = probe.collect(String, "/pipeline/metrics", LATCHED,
                                               until=lambda ms: any('"kinematic_mapping", "clip": "jump"' in m.data
                                                                    for m in ms))
        info.event = ClipInfo.EVENT_START
        clip_pub.publish(info)
        for f in frames:
            f.clip_id = "jump"
            frame_pub.publish(f)
        end = ClipInfo(event=ClipInfo.EVENT_END, clip_id="jump", frame_rate_hz=info.frame_rate_hz, frame_count=len(frames))
        clip_pub.publish(end)
        assert got_jump.wait(60), "the mapper said nothing about the jump"
        text = next(m.data for m in jump_results if '"kinematic_mapping", "clip": "jump"' in m.data)
        assert "error" in text and "flight" in text.lower(), text
        assert all(graph.alive().values())
    finally:
        probe.close()
        graph.stop()


def _is_mapper_report(msg) -> bool:
    return '"stage": "kinematic_mapping"' in msg.data and "unknown_markers" in msg.data


def _wait_matched(publisher, n: int, timeout_s: float = 20.0) -> None:
    done = threading.Event()
    deadline = __import__("time").monotonic() + timeout_s
    while publisher.get_subscription_count() < n and __import__("time").monotonic() < deadline:
        done.wait(0.05)
    assert publisher.get_subscription_count() >= n, "subscribers never matched"
