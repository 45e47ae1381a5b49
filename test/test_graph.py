"""Foundation: nodes as separate processes started by the orchestrator exchange custom messages,
call services across processes, carry the localhost discovery settings, and die together."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading

import psutil
import pytest
from retarget_msgs.msg import ClipInfo, MocapFrame
from retarget_msgs.srv import MapDynamic

from retarget_ros.graph_spec import graph_nodes
from retarget_ros.nodes.mocap_player import FRAME_QOS, LATCHED_QOS
from retarget_ros.orchestrator import Graph, NodeDied, NodeSpec
from ros_helpers import RosProbe


@pytest.fixture
def probe(domain_id):
    node = RosProbe(domain_id)
    yield node
    node.close()


def _environ(pid: int) -> dict:
    raw = open(f"/proc/{pid}/environ", "rb").read().split(b"\0")
    return dict(item.decode().split("=", 1) for item in raw if b"=" in item)


def test_player_frames_and_services_cross_processes(synthetic_bag, domain_id, probe):
    from std_srvs.srv import Trigger

    nodes = graph_nodes(["mocap_player", "dynamic_mapping_service"], source=str(synthetic_bag),
                        overrides={"mocap_player": {"autostart": False, "rate": 4.0}})
    # the frames' own event: the END on /mocap/clip may be delivered before the last frames are
    frames, all_frames = probe.collect(MocapFrame, "/mocap/frames", FRAME_QOS, until=lambda ms: len(ms) >= 120)
    _, ended = probe.collect(ClipInfo, "/mocap/clip", LATCHED_QOS, until=lambda ms: ms[-1].event == ClipInfo.EVENT_END)
    with Graph(nodes, domain_id=domain_id, echo_logs=False) as graph:
        graph.wait_ready(timeout=30)
        # Every child carries the project's network settings, set by the orchestrator itself.
        for name, pid in graph.pids().items():
            env = _environ(pid)
            assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST", name
            assert env["ROS_DOMAIN_ID"] == str(domain_id), name
        # Wait until our subscription is matched before starting the data (an event, not a sleep).
        assert probe.call(Trigger, "/mocap_player/start", Trigger.Request()).success
        assert ended.wait(30), "clip end not announced"
        all_frames.wait(10)  # the count is asserted below
        # Custom service across processes: a malformed request gets a clear error, and the server keeps serving.
        req = MapDynamic.Request()
        req.motion.rate_hz = 100.0
        req.motion.joints.joint_names = ["left_knee_joint"]
        resp = probe.call(MapDynamic, "/map_dynamic", req)
        assert resp.status == MapDynamic.Response.STATUS_INVALID_REQUEST
        assert resp.message
        req.zmp_method = "bogus"
        resp2 = probe.call(MapDynamic, "/map_dynamic", req)
        assert resp2.status == MapDynamic.Response.STATUS_INVALID_REQUEST and "zmp_method" in resp2.message
        assert all(graph.alive().values())
    assert len(frames) == 120, f"lost frames: got {len(frames)} of 120"
    assert [f.frame_index for f in frames] == list(range(120))
    assert list(frames[0].point_names) == ["a", "b", "c"]
    assert frames[10].points[1].z == pytest.approx(0.5)


def test_killed_node_stops_graph_and_is_named(synthetic_bag, domain_id):
    nodes = graph_nodes(["mocap_player", "dynamic_mapping_service"], source=str(synthetic_bag),
                        overrides={"mocap_player": {"loop": True}})
    graph = Graph(nodes, domain_id=domain_id, echo_logs=False)
    graph.start()
    try:
        graph.wait_ready(timeout=30)
        victim = graph.procs["dynamic_mapping_service"]
        victim.send_signal(signal.SIGKILL)
        with pytest.raises(NodeDied) as info:
            graph.wait(timeout=30)
        assert info.value.name == "dynamic_mapping_service"
        assert "SIGKILL" in str(info.value)
        assert graph.killed_nodes() == ["dynamic_mapping_service"]  # the orchestrator's probe is then abandoned
    finally:
        codes = graph.stop()
    assert codes["mocap_player"] == 0, "the survivor should stop cleanly on SIGINT"
    assert not any(psutil.pid_exists(p) and psutil.Process(p).status() != psutil.STATUS_ZOMBIE for p in graph.pids().values())


def test_cli_graph_reports_dead_node_and_leaves_no_orphans(synthetic_bag, domain_id, ros_env):
    cmd = [sys.executable, "-m", "retarget_ros.cli", "graph", "--nodes", "mocap_player,dynamic_mapping_service",
           "--source", str(synthetic_bag), "--domain-id", str(domain_id), "--until", "forever"]
    proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ready = threading.Event()
    player_logged = threading.Event()
    out_lines: list[str] = []

    def read_stdout():
        for line in proc.stdout:
            out_lines.append(line)
            if "all nodes discoverable" in line:
                ready.set()
            if line.startswith("[mocap_player]"):
                player_logged.set()

    reader = threading.Thread(target=read_stdout, daemon=True)
    reader.start()
    try:
        assert ready.wait(60), "graph never became ready:\n" + "".join(out_lines)
        children = psutil.Process(proc.pid).children(recursive=True)
        by_name = {}
        for child in children:
            cmdline = " ".join(child.cmdline())
            for node in ("mocap_player", "dynamic_mapping_service"):
                if f"retarget_ros.nodes.{node}" in cmdline:
                    by_name[node] = child
        assert set(by_name) == {"mocap_player", "dynamic_mapping_service"}
        # Log lines carry the node's name (awaited: discoverable can come before the first line).
        assert player_logged.wait(30), "".join(out_lines)
        by_name["mocap_player"].kill()
        err = proc.stderr.read()
        code = proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader.join(5)
    output = err + "".join(out_lines)
    assert code == 3, output
    assert "mocap_player" in err and "SIGKILL" in err, output
    assert any(line.startswith("[mocap_player]") for line in out_lines)
    for child in children:
        assert not child.is_running() or child.status() == psutil.STATUS_ZOMBIE, f"orphan left: {child.pid}\n{output}"


def test_orchestrator_killed_hard_takes_children_with_it(synthetic_bag, domain_id, ros_env):
    cmd = [sys.executable, "-m", "retarget_ros.cli", "graph", "--nodes", "mocap_player,dynamic_mapping_service",
           "--source", str(synthetic_bag), "--domain-id", str(domain_id), "--until", "forever"]
    proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        for line in proc.stdout:
            if "all nodes discoverable" in line:
                break
        children = psutil.Process(proc.pid).children(recursive=True)
        assert len(children) >= 2
        proc.send_signal(signal.SIGKILL)  # no chance to clean up: PDEATHSIG must do it
        proc.wait(10)
        gone, alive = psutil.wait_procs(children, timeout=15)
        assert not alive, f"orphans: {[c.pid for c in alive]}"
    finally:
        if proc.poll() is None:
            proc.kill()


def test_sigterm_stops_graph_cleanly(synthetic_bag, domain_id, ros_env):
    cmd = [sys.executable, "-m", "retarget_ros.cli", "graph", "--nodes", "mocap_player,dynamic_mapping_service",
           "--source", str(synthetic_bag), "--domain-id", str(domain_id), "--until", "forever"]
    proc = subprocess.Popen(cmd, env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines = []
    for line in proc.stdout:
        lines.append(line)
        if "all nodes discoverable" in line:
            break
    proc.send_signal(signal.SIGTERM)
    try:
        rest, _ = proc.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()
        rest, _ = proc.communicate()
        pytest.fail("the orchestrator did not stop within 60 s of SIGTERM:\n" + "".join(lines) + rest)
    assert proc.returncode == 130, "".join(lines) + rest
    assert "stopped: mocap_player (exit status 0), dynamic_mapping_service (exit status 0)" in rest, rest


def test_a_clip_preset_reaches_the_nodes_it_configures():
    """graph_nodes(preset=...) passes the preset to the kinematic mapper (lower-body options), the
    dynamic-mapping service (dynamic options) and the balance controller (gains), and to no other node."""
    configured = ("kinematic_mapper", "dynamic_mapping_service", "balance_controller")
    with_preset = {s.name: s.params for s in graph_nodes(None, source="x.mcap", preset="walk")}
    assert all(with_preset[n]["preset"] == "walk" for n in configured)
    assert all("preset" not in p for n, p in with_preset.items() if n not in configured)
    assert all("preset" not in s.params for s in graph_nodes(None, source="x.mcap"))


def test_a_node_that_outlives_its_stop_grace_is_timed_and_leaves_its_stack(tmp_path):
    """Graph.stop escalates past a node that ignores SIGINT: SIGUSR1 first (the stack of every
    thread lands in the node's log, as node_runner registers it), then SIGTERM; the stop time is
    recorded and named. No ROS here: the stuck process only has to ignore the signal."""
    (tmp_path / "stuck_node.py").write_text(
        "import faulthandler, signal, threading\n"
        "faulthandler.register(signal.SIGUSR1, all_threads=True)\n"
        "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
        "print('ready', flush=True)\n"
        "threading.Event().wait()\n")
    graph = Graph([NodeSpec("stuck", "stuck_node")], extra_env={"PYTHONPATH": str(tmp_path)}, echo_logs=False)
    graph.start()
    graph.wait(until=lambda: "ready" in graph.logs["stuck"], timeout=20)
    codes = graph.stop(grace_s=0.5)
    assert codes == {"stuck": -signal.SIGTERM}
    assert graph.stop_seconds["stuck"] >= 0.5
    log = "\n".join(graph.logs["stuck"])
    assert "stuck_node.py" in log and "most recent call first" in log, log
    assert graph.slow_stops(threshold_s=0.3).startswith("stuck ")
    assert graph.slow_stops(threshold_s=60.0) == ""


def test_a_node_whose_stop_hangs_dumps_its_stack_and_exits(tmp_path, ros_env):
    """node_runner's stop watchdog: a node stuck in its own close() after SIGINT prints every
    thread's stack and exits on its own (status 1) within SHUTDOWN_WATCHDOG_S, so it can neither
    hang the graph's stop nor outlive a dead orchestrator."""
    from retarget_ros.ros.node_runner import SHUTDOWN_WATCHDOG_S

    script = tmp_path / "stuck_close.py"
    script.write_text(
        "import threading\n"
        "from rclpy.node import Node\n"
        "from retarget_ros.ros.node_runner import run_node\n"
        "class StuckClose(Node):\n"
        "    def __init__(self):\n"
        "        super().__init__('stuck_close')\n"
        "        print('ready', flush=True)\n"
        "    def close(self):\n"
        "        threading.Event().wait()\n"
        "raise SystemExit(run_node(StuckClose))\n")
    proc = subprocess.Popen([sys.executable, str(script)], env=ros_env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGINT)
        rest = proc.stdout.read()
        assert proc.wait(SHUTDOWN_WATCHDOG_S + 10) == 1, rest
        assert "most recent call first" in rest and "in close" in rest, rest
    finally:
        if proc.poll() is None:
            proc.kill()
