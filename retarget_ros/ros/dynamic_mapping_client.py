"""Example client of the dynamic-mapping service, usable from any node.

    client = DynamicMappingClient(node)
    response = client.call(robot_motion, zmp_method="projection", timeout_s=60)

``call`` raises ServiceUnavailable or ServiceTimeout (never hangs); a response with a non-OK
status is returned as is, its ``message`` naming the problem. It must be called from a thread
other than the one spinning ``node`` (or from a node with no executor: it then spins itself).
"""

from __future__ import annotations

import threading

from retarget_msgs.srv import MapDynamic

from ..robot_motion import RobotMotion
from .messages import robot_motion_msg

SERVICE = "/map_dynamic"


class ServiceUnavailable(RuntimeError):
    pass


class ServiceTimeout(TimeoutError):
    pass


class DynamicMappingClient:
    def __init__(self, node, service: str = SERVICE, callback_group=None):
        self.node = node
        self.service = service
        self.client = node.create_client(MapDynamic, service, callback_group=callback_group)

    def call(self, motion, zmp_method: str = "projection", timeout_s: float = 60.0, wait_s: float = 10.0,
             padding_s: float = 0.0, epsilon_m: float = 0.0, max_iterations: int = 0, executor=None):
        if not self.client.wait_for_service(timeout_sec=wait_s):
            raise ServiceUnavailable(f"service {self.service} not available after {wait_s:.0f} s")
        req = MapDynamic.Request()
        req.motion = robot_motion_msg(motion) if isinstance(motion, RobotMotion) else motion
        req.zmp_method = zmp_method
        req.padding_s, req.epsilon_m, req.max_iterations = float(padding_s), float(epsilon_m), int(max_iterations)
        future = self.client.call_async(req)
        if executor is not None:
            executor.spin_until_future_complete(future, timeout_sec=timeout_s)
        else:
            done = threading.Event()
            future.add_done_callback(lambda _f: done.set())
            done.wait(timeout_s)
        if not future.done():
            # A server restarted mid-call never answers: give up, clean the pending request.
            self.client.remove_pending_request(future)
            raise ServiceTimeout(f"service {self.service} gave no answer within {timeout_s:.0f} s")
        return future.result()
