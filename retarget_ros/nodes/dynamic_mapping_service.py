"""Dynamic-mapping service node (paper Sec. IV): serves retarget_msgs/srv/MapDynamic on
/map_dynamic. Bad requests get STATUS_INVALID_REQUEST with a message naming the problem; the
server keeps serving."""

from __future__ import annotations

import time
import traceback
from dataclasses import replace

from rclpy.node import Node
from retarget_msgs.srv import MapDynamic

from ..dynamic_mapping import DynamicOptions, map_dynamic, validate_motion
from ..errors import RetargetError
from ..presets import load_preset
from ..robot_model import RobotModel
from ..ros.messages import robot_motion_from_msg, robot_motion_msg
from ..ros.node_runner import run_node

SERVICE = "/map_dynamic"


class DynamicMappingService(Node):
    def __init__(self) -> None:
        super().__init__("dynamic_mapping_service")
        self.declare_parameter("robot", "g1")
        self.declare_parameter("padding_s", 3.0)
        self.declare_parameter("epsilon_m", 1e-4)
        self.declare_parameter("max_iterations", 20)
        self.declare_parameter("preset", "")  # config/presets/NAME.yaml: its dynamic options as this server's defaults (the parameters above and a request's fields still win)
        preset = self.get_parameter("preset").value
        self.base_options = load_preset(preset).dynamic_options() if preset else DynamicOptions()
        self.robot = RobotModel.load(self.get_parameter("robot").value)
        self.create_service(MapDynamic, SERVICE, self._serve)
        self.get_logger().info(f"serving {SERVICE} for robot '{self.robot.name}'")

    def _options(self, req) -> DynamicOptions:
        p = lambda name: self.get_parameter(name).value  # noqa: E731
        return replace(
            self.base_options,
            zmp_method=req.zmp_method or "projection",
            padding_s=req.padding_s if req.padding_s > 0 else float(p("padding_s")),
            epsilon_m=req.epsilon_m if req.epsilon_m > 0 else float(p("epsilon_m")),
            max_iterations=req.max_iterations if req.max_iterations > 0 else int(p("max_iterations")),
        )

    def _serve(self, req, resp):
        t0 = time.monotonic()
        self.get_logger().info(f"request: clip '{req.motion.clip_id}', {len(req.motion.joints.points)} frames, "
                               f"{req.zmp_method or 'projection'}")
        try:
            options = self._options(req)
            if options.zmp_method not in ("projection", "nakaoka"):
                raise ValueError(f"zmp_method must be 'projection' or 'nakaoka', got '{options.zmp_method}'")
            motion = robot_motion_from_msg(req.motion)
            if motion.robot and motion.robot != self.robot.name:
                raise ValueError(f"motion is for robot '{motion.robot}' but this server maps for '{self.robot.name}'")
            validate_motion(motion, self.robot)
        except (ValueError, RetargetError) as exc:
            resp.status, resp.message = MapDynamic.Response.STATUS_INVALID_REQUEST, f"invalid request: {exc}"
            self.get_logger().warning(resp.message)
            return resp
        try:
            result = map_dynamic(motion, self.robot, options)
        except RetargetError as exc:
            resp.status, resp.message = MapDynamic.Response.STATUS_INVALID_REQUEST, f"invalid request: {exc}"
            self.get_logger().warning(resp.message)
            return resp
        except Exception as exc:  # keep serving: report, don't die
            resp.status, resp.message = MapDynamic.Response.STATUS_INTERNAL_ERROR, f"internal error: {exc!r}"
            self.get_logger().error(resp.message + "\n" + traceback.format_exc())
            return resp
        resp.status = MapDynamic.Response.STATUS_OK if result.converged else MapDynamic.Response.STATUS_NOT_CONVERGED
        resp.message = result.summary()
        resp.motion = robot_motion_msg(result.motion)
        resp.iterations = result.iterations
        resp.pelvis_change_m = [float(c) for c in result.pelvis_change_m]
        resp.zmp_min_margin_m = float(result.zmp_min_margin_m)
        resp.zmp_in_support_fraction = float(result.zmp_in_support_fraction)
        resp.zmp_rms_error_m = float(result.zmp_rms_error_m)
        resp.pelvis_rms_to_scaled_actor_m = float(result.pelvis_rms_to_scaled_actor_m)
        resp.solve_time_s = time.monotonic() - t0
        self.get_logger().info(f"clip '{motion.clip}' ({motion.frame_count} frames, {options.zmp_method}): {resp.message}")
        return resp


def main(args=None) -> int:
    return run_node(DynamicMappingService, args)


if __name__ == "__main__":
    raise SystemExit(main())
