"""Perform a stored stable motion with the robot bridge and the balance controller as separate
processes (``retarget-ros perform``): the orchestrator latches the motion on /stable_motion and
waits for the controller's end-of-performance event and metrics."""

from __future__ import annotations

import threading
import time

from ..graph_spec import graph_nodes
from ..orchestrator import Graph
from .graph_probe import GraphProbe


def perform_in_graph(motion, robot: str, enabled: dict, control_rate_hz: float = 200.0, lockstep: bool = True,
                     domain_id: int | None = None, timeout_s: float = 600.0, echo_logs: bool = True,
                     preset: str | None = None) -> dict:
    from retarget_msgs.msg import RobotMotion as RobotMotionMsg
    from std_msgs.msg import String

    from ..ros.messages import robot_motion_msg
    from ..ros.metrics_topic import TOPIC, parse_metrics
    from ..ros.qos import LATCHED

    overrides = {
        "robot_bridge": {"control_rate_hz": control_rate_hz, "lockstep": lockstep, "publish_clock": True},
        "balance_controller": {"control_rate_hz": control_rate_hz,
                               **{f"{k}_enabled": bool(v) for k, v in enabled.items()}},
    }
    nodes = graph_nodes(["robot_bridge", "balance_controller"], robot=robot, overrides=overrides, preset=preset)
    graph = Graph(nodes, domain_id=domain_id, echo_logs=echo_logs)
    result: dict = {}
    done = threading.Event()

    def on_metrics(msg: String) -> None:
        m = parse_metrics(msg.data)
        if m["stage"] == "performance" and m["clip"] == motion.clip:
            result.update(m["metrics"])
            done.set()

    graph.start()
    probe = None
    try:
        probe = GraphProbe(graph.domain_id, name="retarget_perform")
        graph.wait_ready(timeout=60, probe=probe)
        probe.node.create_subscription(String, TOPIC, on_metrics, LATCHED)
        pub = probe.node.create_publisher(RobotMotionMsg, "/stable_motion", LATCHED)
        pub.publish(robot_motion_msg(motion))
        t0 = time.monotonic()

        graph.wait(until=done.is_set, timeout=timeout_s)
        result["wall_time_s"] = time.monotonic() - t0
        result["real_time_factor"] = motion.duration_s / result["wall_time_s"]
        return result
    finally:
        if probe is not None:
            probe.close()
        graph.stop()
