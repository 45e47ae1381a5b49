"""A small rclpy participant for watching the ROS graph (node discovery) from a tool or test."""

from __future__ import annotations

from ..ros_env import apply_ros_environment


class GraphProbe:
    def __init__(self, domain_id: int | None = None, name: str = "retarget_graph_probe"):
        apply_ros_environment(domain_id)
        import rclpy
        from rclpy.context import Context

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context, start_parameter_services=False)
        self._guard = self.node.create_guard_condition(lambda: None)
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def node_names(self) -> set[str]:
        return {name for name, _ns in self.node.get_node_names_and_namespaces()}

    def wait_for_graph_change(self, timeout_s: float) -> None:
        # rclpy has no wait on graph events (ros2/rclpy#929; its own wait_for_node polls too):
        # spin briefly so discovery traffic is processed, then the caller looks again.
        self.executor.spin_once(timeout_sec=timeout_s)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)

    # --- small conveniences for the orchestrator and tests ------------------------------------
    def call_trigger(self, service: str, timeout_s: float = 10.0) -> str:
        """Call a std_srvs/Trigger service; returns its message or raises RuntimeError."""
        from std_srvs.srv import Trigger

        client = self.node.create_client(Trigger, service)
        try:
            if not client.wait_for_service(timeout_sec=timeout_s):
                raise RuntimeError(f"service {service} not available after {timeout_s:.0f} s")
            future = client.call_async(Trigger.Request())
            self.executor.spin_until_future_complete(future, timeout_sec=timeout_s)
            if not future.done():
                raise RuntimeError(f"service {service} did not answer within {timeout_s:.0f} s")
            result = future.result()
            if not result.success:
                raise RuntimeError(f"service {service} refused: {result.message}")
            return result.message
        finally:
            self.node.destroy_client(client)

    def watch_clip_events(self, topic: str, callback) -> None:
        """Subscribe (latched QoS) to a retarget_msgs/ClipInfo topic; callback(msg) per event."""
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from retarget_msgs.msg import ClipInfo

        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.node.create_subscription(ClipInfo, topic, callback, qos)

    def spin_once(self, timeout_s: float) -> None:
        self.executor.spin_once(timeout_sec=timeout_s)
