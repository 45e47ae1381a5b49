"""Balance-controller node (paper Sec. V): performs /stable_motion on the robot bridge.

Each tick it gathers the bridge's messages of one stamp (joint states, IMU, both foot wrenches,
ZMP, status), runs the pelvis-ZMP controller (Eq. 13), the IMU pelvis roll/pitch PI (Eq. 14) and
the foot-landing impedance control, and answers with /robot/joint_commands of the same stamp
(lockstep). Publishes /balance/debug every tick and /performance/clip at start and end.
Gains come from a YAML (``gains``); each controller can be switched off by a parameter.
"""

from __future__ import annotations

import threading

import numpy as np
from rclpy.node import Node
from retarget_msgs.msg import BalanceDebug, ClipInfo
from retarget_msgs.msg import RobotMotion as RobotMotionMsg
from sensor_msgs.msg import JointState

from ..balance.controller import CONTROLLERS, EXTENSIONS, BalanceController, load_gains
from ..perform import entry
from ..presets import load_preset
from ..balance.metrics import tracking_figures
from ..config import merged, resolve_named
from ..robot_model import RobotModel
from ..ros import robot_io
from ..ros.messages import time_msg
from ..ros.metrics_topic import metrics_message, metrics_publisher
from ..ros.node_runner import run_node
from ..ros.qos import CONTROL, LATCHED


class BalanceControllerNode(Node):
    def __init__(self) -> None:
        super().__init__("balance_controller")
        self.declare_parameter("robot", "g1")
        self.declare_parameter("gains", "default")
        self.declare_parameter("control_rate_hz", 200.0)
        self.declare_parameter("settle_before_s", 0.5)
        self.declare_parameter("settle_after_s", 0.5)
        self.declare_parameter("preset", "")  # config/presets/NAME.yaml: its balance gains over ``gains``
        self.robot = RobotModel.load(self.get_parameter("robot").value)
        self.gains = load_gains(resolve_named("controllers", self.get_parameter("gains").value))
        if self.get_parameter("preset").value:
            self.gains = merged(self.gains, load_preset(self.get_parameter("preset").value).balance)
        # one switch per controller: the paper's three (on), the extensions (off); the gains file's
        # ``enabled`` map gives the defaults
        switches = {c: True for c in CONTROLLERS} | {c: False for c in EXTENSIONS}
        switches.update(self.gains.get("enabled", {}) or {})
        for name, on in switches.items():
            self.declare_parameter(f"{name}_enabled", bool(on))
        self.rate = float(self.get_parameter("control_rate_hz").value)
        self.enabled = {n: bool(self.get_parameter(f"{n}_enabled").value) for n in switches}
        self.cmd_pub = self.create_publisher(JointState, robot_io.COMMANDS, CONTROL)
        self.debug_pub = self.create_publisher(BalanceDebug, "/balance/debug", CONTROL)
        self.perf_pub = self.create_publisher(ClipInfo, "/performance/clip", LATCHED)
        self.metrics_pub = metrics_publisher(self)
        for key in robot_io.TICK_PARTS:
            msg_type, topic = robot_io.STATE_TOPICS[key]
            self.create_subscription(msg_type, topic, lambda m, k=key: self._on_part(k, m), CONTROL)
        self.create_subscription(RobotMotionMsg, "/stable_motion", self._on_motion, LATCHED)
        self.lock = threading.Lock()
        self.pending: dict[int, dict] = {}
        self.controller: BalanceController | None = None
        self.motion = None
        self.answered: dict[int, JointState] = {}
        self.get_logger().info(f"controllers: {', '.join(k for k, v in self.enabled.items() if v) or 'all off (open loop)'}")

    # --- a new motion to perform -----------------------------------------------------------------
    def _on_motion(self, msg: RobotMotionMsg) -> None:
        motion = robot_io.motion_from_msg_or_log(msg, self.get_logger())
        if motion is None:
            return
        with self.lock:
            self.motion = motion
            self.controller = BalanceController(self.robot, motion, self.gains, self.enabled)
            # the same entry as the bridge's: a clip that starts (ends) in motion is not held still
            _, hold_before, hold_after = entry(motion, self.robot)
            before = float(self.get_parameter("settle_before_s").value) if hold_before else 0.0
            after = float(self.get_parameter("settle_after_s").value) if hold_after else 0.0
            self.n_before = int(round(before * self.rate))
            self.n_total = self.n_before + int(round(motion.duration_s * self.rate)) + int(round(after * self.rate))
            self.pending.clear()
            self.answered.clear()
            self.log = {"zmp_m": [], "zmp_d": [], "margin": [], "q_err": [], "fell": False, "reason": ""}
            self.finished = False
            self.start_tick = None
        info = ClipInfo(event=ClipInfo.EVENT_START, clip_id=motion.clip, frame_rate_hz=motion.rate_hz,
                        frame_count=motion.frame_count)
        self.perf_pub.publish(info)
        self.get_logger().info(f"performing '{motion.clip}': {motion.frame_count} frames, {self.n_total} ticks")

    # --- one tick ------------------------------------------------------------------------------------
    def _on_part(self, key: str, msg) -> None:
        stamp = robot_io.stamp_key(msg.header.stamp)
        with self.lock:
            if self.controller is None or self.finished:
                return
            if stamp in self.answered:  # the bridge re-sent a tick: answer again, same command
                if key == "joints":
                    self.cmd_pub.publish(self.answered[stamp])
                return
            parts = self.pending.setdefault(stamp, {})
            parts[key] = msg
            if len(parts) < len(robot_io.TICK_PARTS):
                return
            del self.pending[stamp]
            for old in [s for s in self.pending if s < stamp]:
                del self.pending[old]  # incomplete older ticks can no longer be answered
            self._tick(stamp, parts)

    def _tick(self, stamp: int, parts: dict) -> None:
        status = parts["status"]
        if status.clip_id != self.motion.clip:
            # a state from before the bridge's reset to this clip (the controller can get the motion
            # first): answering it fed the controller a wrong first tick, and the run came out
            # otherwise (demo clip, G1: ZMP RMS 39 instead of 27 mm, inside 97.1 instead of 100 %)
            return
        if self.start_tick is None:
            self.start_tick = status.tick
        k = status.tick - self.start_tick
        meas = robot_io.decode_state(parts, self.robot)
        if meas.fallen or k >= self.n_total:
            self._finish(meas)
            return
        t_clip = (k - self.n_before) / self.rate
        q_cmd, dbg = self.controller.update(t_clip, meas, 1.0 / self.rate)
        cmd = robot_io.encode_command(q_cmd, dbg.get("joint_velocity_cmd"), self.robot.joint_names, parts["joints"].header.stamp)
        self.cmd_pub.publish(cmd)
        self.answered = {stamp: cmd}
        self._record(k, t_clip, meas, dbg, parts["joints"].header.stamp)

    def _record(self, k, t_clip, meas, dbg, stamp) -> None:
        m = self.motion
        frame = int(np.clip(round(t_clip * m.rate_hz), 0, m.frame_count - 1))
        margin = meas.zmp_margin  # the bridge's, at the simulator's sole poses (as perform() measures)
        if 0 <= t_clip <= m.duration_s:
            self.log["zmp_m"].append(meas.zmp.copy())
            self.log["zmp_d"].append(np.asarray(dbg["zmp_desired"], float))
            self.log["margin"].append(margin)
            self.log["q_err"].append(meas.q_joints - self.controller.desired(t_clip).q_joints)
        d = BalanceDebug(frame_index=frame, zmp_margin=margin, pelvis_zmp_enabled=self.enabled["pelvis_zmp"],
                         orientation_enabled=self.enabled["orientation"], foot_impedance_enabled=self.enabled["foot_impedance"])
        d.header.stamp, d.header.frame_id = stamp, "world"
        d.zmp_desired.x, d.zmp_desired.y = (float(v) for v in dbg["zmp_desired"])
        d.zmp_measured.x, d.zmp_measured.y = (float(v) for v in meas.zmp)
        _vec(d.pelvis_desired, dbg["pelvis_desired"])
        _vec(d.pelvis_measured, dbg["pelvis_measured"])
        _vec(d.pelvis_error, dbg["pelvis_error"])
        if "pelvis_zmp" in dbg:
            _vec(d.pelvis_zmp_term, list(dbg["pelvis_zmp"]["offset"]) + [0.0])
        if "orientation" in dbg:
            _vec(d.orientation_term, list(dbg["orientation"]["correction"]) + [0.0])
        if "foot_impedance" in dbg:
            off = dbg["foot_impedance"]["offsets"]
            d.left_foot_impedance_dz, d.right_foot_impedance_dz = float(off["left"][0]), float(off["right"][0])
        if "step_adjust" in dbg:
            off = dbg["step_adjust"]["offsets"]
            _vec(d.left_step_adjust_offset, list(off["left"][:2]) + [0.0])
            _vec(d.right_step_adjust_offset, list(off["right"][:2]) + [0.0])
        if "swing_guard" in dbg:
            d.left_swing_guard_raise, d.right_swing_guard_raise = (float(dbg["swing_guard"]["raise"][f]) for f in ("left", "right"))
        if "swing_clearance" in dbg:
            d.left_swing_clearance_raise, d.right_swing_clearance_raise = (float(dbg["swing_clearance"][f]) for f in ("left", "right"))
        d.step_adjust_enabled = bool(self.enabled.get("step_adjust", False))
        d.swing_guard_enabled = bool(self.enabled.get("swing_guard", False))
        d.swing_clearance_enabled = bool(self.enabled.get("swing_clearance", False))
        self.debug_pub.publish(d)

    def _finish(self, meas) -> None:
        self.finished = True
        log = self.log
        fig = tracking_figures(log["zmp_m"], log["zmp_d"], log["margin"], log["q_err"])
        metrics = {
            "fell": bool(meas.fallen), "fall_reason": meas.fall_reason,
            "ticks": len(log["margin"]), "control_rate_hz": self.rate,
            "zmp_in_support_fraction": fig["zmp_in_support_fraction"],
            "measured_zmp_min_margin_m": fig["zmp_min_margin_m"],
            "zmp_rms_error_m": fig["zmp_rms_error_m"],
            "joint_tracking_rms_rad": fig["joint_tracking_rms_rad"],
            "controllers": self.enabled,
        }
        self.metrics_pub.publish(metrics_message("performance", self.motion.clip, metrics))
        end = ClipInfo(event=ClipInfo.EVENT_END, clip_id=self.motion.clip, frame_rate_hz=self.motion.rate_hz,
                       frame_count=self.motion.frame_count)
        end.header.stamp = time_msg(meas.time)
        self.perf_pub.publish(end)
        verdict = f"FELL ({meas.fall_reason})" if meas.fallen else "no fall"
        self.get_logger().info(f"performance of '{self.motion.clip}' done: {verdict}, ZMP inside support "
                               f"{100 * metrics['zmp_in_support_fraction']:.1f}%, ZMP RMS {1000 * metrics['zmp_rms_error_m']:.1f} mm")


def _vec(v, xyz) -> None:
    v.x, v.y, v.z = (float(a) for a in xyz)


def main(args=None) -> int:
    return run_node(BalanceControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
