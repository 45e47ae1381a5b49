"""Test-side ROS participant: a node spun in a background thread, waits on events not sleeps."""

from __future__ import annotations

import threading
import time

from retarget_ros.tools.graph_probe import GraphProbe


class RosProbe(GraphProbe):
    """The project's probe (spun in a background thread) with test conveniences."""

    def __init__(self, domain_id: int, name: str = "test_probe"):
        super().__init__(domain_id, name=name)

    def collect(self, msg_type, topic: str, qos, until=None):
        """Subscribe; returns (list of messages, Event set when until(msgs) becomes true)."""
        msgs: list = []
        done = threading.Event()

        def cb(m):
            msgs.append(m)
            if until is not None and until(msgs):
                done.set()

        self.node.create_subscription(msg_type, topic, cb, qos)
        return msgs, done

    def call(self, srv_type, name: str, request, timeout_s: float = 30.0):
        client = self.node.create_client(srv_type, name)
        assert client.wait_for_service(timeout_sec=timeout_s), f"service {name} not available"
        return self.wait_future(client.call_async(request), timeout_s, f"service {name}")


def wait_for_line(lines, needle: str, timeout_s: float) -> bool:
    """Whether a log line containing ``needle`` shows up in ``lines`` (a live list) in time."""
    deadline = time.monotonic() + timeout_s
    tick = threading.Event()
    while time.monotonic() < deadline:
        if any(needle in line for line in list(lines)):
            return True
        tick.wait(0.05)
    return False
