"""Test-side ROS participant: a node spun in a background thread, waits on events not sleeps."""

from __future__ import annotations

import threading
import time

from retarget_ros.ros_env import apply_ros_environment


class RosProbe:
    def __init__(self, domain_id: int, name: str = "test_probe"):
        apply_ros_environment(domain_id)
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor

        self.rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = MultiThreadedExecutor(num_threads=2, context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        try:
            self.executor.spin()
        except Exception:  # shut down from close()
            pass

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
        future = client.call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        assert done.wait(timeout_s), f"service {name} gave no answer in {timeout_s} s"
        return future.result()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def wait_for_line(lines, needle: str, timeout_s: float) -> bool:
    """Whether a log line containing ``needle`` shows up in ``lines`` (a live list) in time."""
    deadline = time.monotonic() + timeout_s
    tick = threading.Event()
    while time.monotonic() < deadline:
        if any(needle in line for line in list(lines)):
            return True
        tick.wait(0.05)
    return False
