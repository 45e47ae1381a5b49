"""A small rclpy participant for the orchestrator, tools and benches: watches the ROS graph, calls
services, subscribes and records. Its executor spins in a background thread, so every wait here
is on an event and heavy topics (a recorder) are served while the caller waits; with
``spin_thread=False`` the caller spins (a latency bench that wants no second thread)."""

from __future__ import annotations

import threading

from .. import stop_request
from ..ros_env import apply_ros_environment

# Probes closed without destroying their DDS participant (see GraphProbe.close); the process must
# then end through exit_if_abandoned(), which skips the interpreter's teardown of these objects.
_ABANDONED: list = []


class GraphProbe:
    def __init__(self, domain_id: int | None = None, name: str = "retarget_graph_probe", threads: int = 2,
                 spin_thread: bool = True):
        apply_ros_environment(domain_id)
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context, start_parameter_services=False)
        if threads > 1:
            self.executor = MultiThreadedExecutor(num_threads=threads, context=self.context)
        else:
            self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = None
        self._closing = threading.Event()
        if spin_thread:
            self._thread = threading.Thread(target=self._spin, daemon=True, name=f"spin-{name}")
            self._thread.start()

    def _spin(self) -> None:
        # Its own loop rather than executor.spin(): close() ends it and joins this thread before
        # anything is destroyed (destroying entities under a spinning executor can crash).
        while not self._closing.is_set() and self.context.ok():
            self.executor.spin_once(timeout_sec=0.5)

    def node_names(self) -> set[str]:
        return {name for name, _ns in self.node.get_node_names_and_namespaces()}

    def wait_for_graph_change(self, timeout_s: float) -> None:
        # rclpy has no wait on graph events (ros2/rclpy#929; its own wait_for_node polls too):
        # the caller looks again after this bounded pause while discovery runs in the spin thread.
        if self._thread is None:
            self.executor.spin_once(timeout_sec=timeout_s)
        else:
            stop_request.pause(timeout_s)

    def wait_until(self, cond, timeout_s: float, what: str, poll_s: float = 0.02) -> None:
        """For conditions with no event in rclpy (discovery, matching): look until cond() holds."""
        import time

        deadline = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{what} not within {timeout_s:.0f} s")
            self.wait_for_graph_change(poll_s)

    def call_trigger(self, service: str, timeout_s: float = 10.0) -> str:
        """Call a std_srvs/Trigger service; returns its message or raises RuntimeError."""
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, service)
        try:
            if not self.wait_for_service(client, timeout_s):
                raise RuntimeError(f"service {service} not available after {timeout_s:.0f} s")
            result = self.wait_future(client.call_async(Trigger.Request()), timeout_s, service)
            if not result.success:
                raise RuntimeError(f"service {service} refused: {result.message}")
            return result.message
        finally:
            self.node.destroy_client(client)

    def wait_for_service(self, client, timeout_s: float) -> bool:
        """client.wait_for_service, but a stop request ends the wait (rclpy's sleeps through it)."""
        try:
            self.wait_until(client.service_is_ready, timeout_s, "service")
        except TimeoutError:
            return False
        return True

    def wait_future(self, future, timeout_s: float, what: str):
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        if self._thread is None:
            self.executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        if not stop_request.wait_event(done, 0 if self._thread is None else timeout_s):
            raise RuntimeError(f"{what} did not answer within {timeout_s:.0f} s")
        return future.result()

    def watch_clip_events(self, topic: str, callback) -> None:
        """Subscribe (latched QoS) to a retarget_msgs/ClipInfo topic; callback(msg) per event."""
        from retarget_msgs.msg import ClipInfo

        from ..ros.qos import LATCHED

        self.node.create_subscription(ClipInfo, topic, callback, LATCHED)

    def close(self, destroy_participant: bool = True) -> None:
        """Stop spinning, wait for running callbacks, then destroy the node and the context.

        ``destroy_participant=False`` after a peer process was killed by a signal: rmw_fastrtps
        8.4 always adds Fast DDS's shared-memory transport for the LOCALHOST discovery range
        (the XML profile cannot remove it), and a peer killed while writing into a shared port
        can make Fast DDS 2.14 crash (SIGSEGV in SharedMemChannelResource::release) when this
        process later destroys its participant. The probe then only stops spinning; the caller
        ends the process with exit_if_abandoned(), and the OS frees the participant."""
        from ..ros.executor_stop import stop_executor

        self._closing.set()
        if self._thread is not None:
            self.executor.wake()
            self._thread.join()
        stop_executor(self.executor)
        if not destroy_participant:
            _ABANDONED.append(self)
            return
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


def exit_if_abandoned(code: int) -> None:
    """If a probe was closed without destroying its participant: end the process now with
    ``code`` (output flushed), skipping the interpreter's teardown of the DDS objects."""
    import os
    import sys

    if _ABANDONED:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
