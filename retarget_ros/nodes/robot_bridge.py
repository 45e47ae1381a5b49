"""MuJoCo robot-bridge node: the simulated robot behind ROS topics (paper Sec. V's plant).

Takes /robot/joint_commands (sensor_msgs/JointState); publishes /robot/joint_states,
/robot/imu, /robot/left_foot/wrench, /robot/right_foot/wrench, /robot/zmp, /robot/odom,
/robot/status and /visualization/robot, all stamped with simulation time, and /clock when
``publish_clock`` is set. Lockstep mode: physics advances only when the command for the
current tick (same stamp) has arrived; real-time mode: a steady timer steps with the latest
command. A new /stable_motion resets the robot to that motion's first frame.
"""

from __future__ import annotations

import threading
import time

from rclpy.clock import Clock as RosClock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from retarget_msgs.msg import RobotMotion as RobotMotionMsg
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from ..perform import entry
from ..robot_model import RobotModel
from ..ros import robot_io
from ..ros.messages import time_msg
from ..ros.node_runner import run_node
from ..ros.qos import CONTROL, LATCHED, PREVIEW
from ..ros.skeleton_markers import stick_figure
from ..sim.mujoco_robot import SimRobot


class RobotBridge(Node):
    def __init__(self) -> None:
        super().__init__("robot_bridge")
        self.declare_parameter("robot", "g1")
        self.declare_parameter("control_rate_hz", 200.0)
        self.declare_parameter("lockstep", True)
        self.declare_parameter("publish_clock", False)
        self.declare_parameter("resend_period_s", 0.5)
        self.declare_parameter("visualization_rate_hz", 30.0)
        self.robot = RobotModel.load(self.get_parameter("robot").value)
        self.rate = float(self.get_parameter("control_rate_hz").value)
        self.lockstep = bool(self.get_parameter("lockstep").value)
        self.sim = SimRobot(self.robot, self.rate)
        self.pubs = {k: self.create_publisher(t, topic, CONTROL) for k, (t, topic) in robot_io.STATE_TOPICS.items()}
        self.clock_pub = self.create_publisher(Clock, "/clock", 10) if self.get_parameter("publish_clock").value else None
        self.viz_pub = self.create_publisher(MarkerArray, "/visualization/robot", PREVIEW)
        self.create_subscription(JointState, robot_io.COMMANDS, self._on_command, CONTROL)
        self.create_subscription(RobotMotionMsg, "/stable_motion", self._on_motion, LATCHED)
        self.lock = threading.Lock()
        self.tick = 0
        self.clip_id = ""  # the clip the simulator was last reset to
        self.state = self.sim.state()
        self.last_q, self.last_v = self.state.q_joints.copy(), None
        self._wall_t0 = time.monotonic()
        self._last_sent = 0.0
        self._last_viz = 0.0
        steady = RosClock(clock_type=ClockType.STEADY_TIME)
        if self.lockstep:
            # Re-sends the current tick until its command comes: a controller that joins late
            # or a lost message cannot stall the loop.
            self.create_timer(float(self.get_parameter("resend_period_s").value), self._resend, clock=steady)
        else:
            self.create_timer(1.0 / self.rate, self._realtime_step, clock=steady)
        self.get_logger().info(f"MuJoCo '{self.robot.name}' at {self.rate:g} Hz, "
                               f"{'lockstep' if self.lockstep else 'real time'} ({self.sim.n_substeps} substeps)")
        self._publish_state()

    def _on_motion(self, msg: RobotMotionMsg) -> None:
        motion = robot_io.motion_from_msg_or_log(msg, self.get_logger())
        if motion is None:
            return
        v0, _, _ = entry(motion, self.robot)  # a clip that starts in motion is entered moving
        with self.lock:
            self.state = self.sim.reset(motion.q_full(0), v0)
            self.tick = 0
            self.clip_id = motion.clip
            self.last_q, self.last_v = self.state.q_joints.copy(), None
            self._wall_t0 = time.monotonic()
        self.get_logger().info(f"reset to the first frame of '{motion.clip}' ({motion.frame_count} frames"
                               f"{', entered moving' if v0 is not None else ''})")
        self._publish_state()

    def _on_command(self, msg: JointState) -> None:
        try:
            q, v = robot_io.decode_command(msg, self.robot.joint_names)
        except ValueError as exc:
            self.get_logger().error(f"command ignored: {exc}", throttle_duration_sec=2.0)
            return
        with self.lock:
            self.last_q, self.last_v = q, v
            if not self.lockstep:
                return
            if robot_io.stamp_key(msg.header.stamp) != robot_io.stamp_key(self._stamp()):
                return  # a late duplicate for an earlier tick
            self._step()
        self._publish_state()

    def _realtime_step(self) -> None:
        with self.lock:
            self._step()
        self._publish_state()

    def _step(self) -> None:
        if self.state.fallen:
            return  # stays down; the status says so
        self.sim.step(self.last_q, self.last_v)
        self.tick += 1
        self.state = self.sim.state()

    def _stamp(self):
        return time_msg(self.tick / self.rate)

    def _resend(self) -> None:
        if time.monotonic() - self._last_sent >= float(self.get_parameter("resend_period_s").value):
            self._publish_state()

    def _publish_state(self) -> None:
        with self.lock:
            sim_t = self.tick / self.rate
            wall = max(time.monotonic() - self._wall_t0, 1e-9)
            msgs = robot_io.encode_state(self.state, self.robot.joint_names, self.tick, sim_t / wall, sim_t,
                                         zmp_margin=self.sim.zmp_margin(self.state), clip_id=self.clip_id)
        if self.clock_pub is not None:
            self.clock_pub.publish(Clock(clock=msgs["joints"].header.stamp))
        # Joint states last: everything else of the tick is already on its way.
        for key in ("imu", "left", "right", "zmp", "odom", "status", "joints"):
            self.pubs[key].publish(msgs[key])
        self._last_sent = time.monotonic()
        self._visualize(msgs["joints"].header.stamp)

    def _visualize(self, stamp) -> None:
        rate = float(self.get_parameter("visualization_rate_hz").value)
        now = time.monotonic()
        if rate <= 0 or now - self._last_viz < 1.0 / rate:
            return
        self._last_viz = now
        points, bones = body_skeleton(self.sim)
        self.viz_pub.publish(stick_figure(points, bones, stamp, "robot", color=(1.0, 0.5, 0.1), offset=(0.0, -1.0, 0.0)))


def body_skeleton(sim):
    """Body origins and parent links of the MuJoCo model: the robot as a stick figure."""
    m, d = sim.model, sim.data
    points = d.xpos[1:].copy()  # body 0 is the world
    bones = [(b - 1, int(m.body_parentid[b]) - 1) for b in range(2, m.nbody) if m.body_parentid[b] > 0]
    return points, bones


def main(args=None) -> int:
    return run_node(RobotBridge, args)


if __name__ == "__main__":
    raise SystemExit(main())
