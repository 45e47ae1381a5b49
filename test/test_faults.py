"""Faults: a node killed mid-run, a service server restarted under a waiting client, a player
restarted between clips. Every wait is on an event or a log line, bounded by a timeout."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time

import psutil
import pytest
from retarget_msgs.msg import MocapFrame, RobotMotion as RobotMotionMsg

from retarget_ros.graph_spec import graph_nodes
from retarget_ros.orchestrator import Graph
from retarget_ros.ros.qos import LATCHED, STREAM
from ros_helpers import RosProbe, wait_for_line


def test_node_killed_mid_demo_is_named_and_bag_stays_readable(short_dance_bag, tmp_path, domain_id, ros_env):
    from retarget_ros.bagio import bag_summary

    out = tmp_path / "demo"
    cmd = [sys.executable, "-m", "retarget_ros.cli", "demo", str(short_dance_bag), "-o", str(out),
           "--domain-id", str(domain_id), "--no-video"]
    proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True)
    reader.start()
    probe = RosProbe(domain_id)
    try:
        # Kill mid-run: once frames are flowing (and so being recorded).
        _, flowing = probe.collect(MocapFrame, "/mocap/frames", STREAM, until=lambda ms: len(ms) >= 30)
        assert flowing.wait(90), "".join(lines)
        victim = [c for c in psutil.Process(proc.pid).children(recursive=True)
                  if "retarget_ros.nodes.human_zmp_estimator" in " ".join(c.cmdline())]
        assert victim
        victim[0].kill()
        code = proc.wait(timeout=60)
    finally:
        probe.close()
        if proc.poll() is None:
            proc.kill()
    reader.join(5)
    text = "".join(lines)
    assert code == 3, text
    assert "node 'human_zmp_estimator' stopped unexpectedly (killed by SIGKILL)" in text
    summary = bag_summary(out / "run_bag")  # closed and readable up to the moment of the kill
    frames = summary["topics"]["/mocap/frames"]["count"]
    assert frames > 0
    assert "stopped:" in text and "mocap_player (0)" in text, text


@pytest.fixture(scope="module")
def long_sway():
    from retarget_ros.perform import synthetic_sway_motion
    from retarget_ros.robot_model import RobotModel

    m = synthetic_sway_motion(RobotModel.load("g1"), duration_s=40.0)
    m.clip = "long_sway"
    return m


def test_service_restarted_while_client_waits_gives_timeout(long_sway, domain_id):
    from retarget_ros.ros.dynamic_mapping_client import DynamicMappingClient, ServiceTimeout

    graph = Graph(graph_nodes(["dynamic_mapping_service"]), domain_id=domain_id, echo_logs=False)
    probe = RosProbe(domain_id)
    replacement = None
    try:
        graph.start()
        graph.wait_ready(timeout=60)
        client = DynamicMappingClient(probe.node)
        outcome = {}

        def call():
            t0 = time.monotonic()
            try:
                client.call(long_sway, timeout_s=15.0)
                outcome["result"] = "answered"
            except ServiceTimeout as exc:
                outcome["result"] = exc
            outcome["elapsed"] = time.monotonic() - t0

        caller = threading.Thread(target=call)
        caller.start()
        assert wait_for_line(graph.logs["dynamic_mapping_service"], "request: clip 'long_sway'", 30)
        graph.procs["dynamic_mapping_service"].send_signal(signal.SIGKILL)  # dies mid-request
        graph.stop()
        replacement = Graph(graph_nodes(["dynamic_mapping_service"]), domain_id=domain_id, echo_logs=False)
        replacement.start()
        replacement.wait_ready(timeout=60)
        caller.join(60)
        assert not caller.is_alive(), "the client hung"
        assert isinstance(outcome["result"], ServiceTimeout), outcome
        assert "no answer within 15 s" in str(outcome["result"])
        assert outcome["elapsed"] < 30
        # The restarted server serves the next call.
        short = DynamicMappingClient(probe.node)
        from retarget_ros.perform import synthetic_sway_motion
        from retarget_ros.robot_model import RobotModel

        m = synthetic_sway_motion(RobotModel.load("g1"), duration_s=1.0)
        resp = short.call(m, timeout_s=60.0)
        assert resp.status in (0, 2), resp.message
    finally:
        probe.close()
        graph.stop()
        if replacement is not None:
            replacement.stop()


AUTOSTART = {"mocap_player": {"autostart": True, "min_subscribers": 2}}  # the estimator and the mapper


def test_player_restart_resets_downstream_and_next_clip_converts(short_dance_bag, domain_id):
    overrides = {"kinematic_mapper": {"call_dynamic_mapping": False}}
    downstream = Graph(graph_nodes(["human_zmp_estimator", "kinematic_mapper"], overrides=overrides),
                       domain_id=domain_id, echo_logs=False)
    probe = RosProbe(domain_id)
    players = []
    try:
        downstream.start()
        downstream.wait_ready(timeout=60)
        mapped, got = probe.collect(RobotMotionMsg, "/kinematic_motion", LATCHED, until=lambda ms: len(ms) >= 1)
        # First player: killed halfway through the clip.
        first = Graph(graph_nodes(["mocap_player"], source=str(short_dance_bag), overrides=AUTOSTART), domain_id=domain_id, echo_logs=False)
        players.append(first)
        first.start()
        assert wait_for_line(downstream.logs["kinematic_mapper"], "clip 'dance3s' started", 60)
        first.procs["mocap_player"].send_signal(signal.SIGKILL)
        first.stop()
        assert not got.is_set(), "a killed clip must not be mapped"
        # Second player: the whole clip again, from the start.
        second = Graph(graph_nodes(["mocap_player"], source=str(short_dance_bag), overrides=AUTOSTART), domain_id=domain_id, echo_logs=False)
        players.append(second)
        second.start()
        assert got.wait(90), "the next clip was not converted:\n" + "\n".join(downstream.logs["kinematic_mapper"][-20:])
        motion = mapped[0]
        assert motion.clip_id == "dance3s"
        log = "\n".join(downstream.logs["kinematic_mapper"])
        assert len(motion.joints.points) == 300, log  # 3 s at 100 Hz: every frame of the new clip, none of the old
        log = "\n".join(downstream.logs["kinematic_mapper"])
        assert "received" not in log, "frames were lost or mixed across the restart"
        assert all(downstream.alive().values())
    finally:
        probe.close()
        for p in players:
            p.stop()
        downstream.stop()
