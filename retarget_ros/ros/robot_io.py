"""The robot bridge's sensor messages, encoded and decoded in one place.

Per control tick the bridge publishes, all stamped with the simulation time of the tick:
sensor_msgs/JointState, sensor_msgs/Imu, one geometry_msgs/WrenchStamped per foot (the ground
reaction in the sole frame ``<foot>_sole``, torque about the sole centre, as a foot F/T sensor
reports it), geometry_msgs/PointStamped ZMP from the wrenches (NaN without load),
nav_msgs/Odometry (simulation ground truth of the pelvis) and retarget_msgs/SimStatus.
The controller rebuilds a measurement from them with no access to the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import PointStamped, WrenchStamped
from nav_msgs.msg import Odometry
from retarget_msgs.msg import SimStatus
from sensor_msgs.msg import Imu, JointState

from ..footprint import FEET
from .messages import time_msg

JOINT_STATES = "/robot/joint_states"
IMU = "/robot/imu"
WRENCH = {"left": "/robot/left_foot/wrench", "right": "/robot/right_foot/wrench"}
ZMP = "/robot/zmp"
ODOM = "/robot/odom"
STATUS = "/robot/status"
COMMANDS = "/robot/joint_commands"
# Every message the bridge publishes per tick: key -> (type, topic).
STATE_TOPICS = {
    "joints": (JointState, JOINT_STATES), "imu": (Imu, IMU), "left": (WrenchStamped, WRENCH["left"]),
    "right": (WrenchStamped, WRENCH["right"]), "zmp": (PointStamped, ZMP), "odom": (Odometry, ODOM),
    "status": (SimStatus, STATUS),
}
# The set of messages the controller gathers for one tick. The odometry (the simulator's true
# pelvis: the performance figures and the ground_truth diagnostic) is one of them: taking the latest
# one instead made a tick read the previous tick's pelvis or its own, as the messages happened to come.
TICK_PARTS = ("joints", "imu", "left", "right", "zmp", "odom", "status")


def motion_from_msg_or_log(msg, logger, topic: str = "/stable_motion"):
    """The RobotMotion of a message, or None after logging why it was rejected."""
    from .messages import robot_motion_from_msg

    try:
        return robot_motion_from_msg(msg)
    except ValueError as exc:
        logger.error(f"{topic} rejected: {exc}")
        return None


def stamp_key(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def encode_state(state, joint_names, tick: int, rtf: float, sim_time: float, zmp_margin: float = float("nan"),
                 clip_id: str = "") -> dict:
    stamp = time_msg(sim_time)
    js = JointState(name=list(joint_names), position=state.q_joints.tolist(), velocity=state.v_joints.tolist())
    js.header.stamp = stamp
    imu = Imu()
    imu.header.stamp, imu.header.frame_id = stamp, "imu"
    imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w = (float(v) for v in state.imu_quat)
    imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = (float(v) for v in state.imu_gyro)
    imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z = (float(v) for v in state.imu_acc)
    out = {"joints": js, "imu": imu}
    for foot in FEET:
        w = state.feet[foot]
        msg = WrenchStamped()
        msg.header.stamp, msg.header.frame_id = stamp, f"{foot}_sole"
        msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = (float(v) for v in w.force_sole)
        msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = (float(v) for v in w.torque_sole)
        out[foot] = msg
    zmp = PointStamped()
    zmp.header.stamp, zmp.header.frame_id = stamp, "world"
    zmp.point.x, zmp.point.y = float(state.zmp[0]), float(state.zmp[1])
    out["zmp"] = zmp
    odom = Odometry()
    odom.header.stamp, odom.header.frame_id, odom.child_frame_id = stamp, "world", "pelvis"
    p = odom.pose.pose
    p.position.x, p.position.y, p.position.z = (float(v) for v in state.pelvis_position)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (float(v) for v in state.pelvis_quat)
    odom.twist.twist.linear.x, odom.twist.twist.linear.y, odom.twist.twist.linear.z = (float(v) for v in state.pelvis_linear_velocity)
    out["odom"] = odom
    status = SimStatus(tick=int(tick), sim_time_s=float(sim_time), real_time_factor=float(rtf), fell=bool(state.fallen),
                       fall_reason=state.fall_reason, left_foot_contact=bool(state.contact["left"]),
                       right_foot_contact=bool(state.contact["right"]), zmp_margin_m=float(zmp_margin),
                       clip_id=clip_id)
    status.header.stamp = stamp
    out["status"] = status
    return out


@dataclass
class FootMeasurement:
    """A foot wrench as the controller sees it: sole frame, plus world axes from kinematics."""

    force: np.ndarray  # world axes
    torque: np.ndarray
    force_sole: np.ndarray
    torque_sole: np.ndarray
    rotation: np.ndarray  # sole -> world (from IMU and joint angles)
    point: np.ndarray


@dataclass
class Measurement:
    """What the balance controller reads each tick (same fields the simulator's SimState has)."""

    time: float
    q_joints: np.ndarray
    v_joints: np.ndarray
    imu_quat: np.ndarray
    imu_gyro: np.ndarray
    imu_acc: np.ndarray
    feet: dict
    contact: dict
    zmp: np.ndarray
    pelvis_position: np.ndarray | None
    fallen: bool
    fall_reason: str
    zmp_margin: float = float("nan")  # the bridge's, at the simulator's sole poses (figures only)


def decode_state(parts: dict, robot) -> Measurement:
    """The controller's Measurement from one tick's messages (``parts``: TICK_PARTS keys; without
    'odom' the true pelvis position is None)."""
    js, imu, status, odom = parts["joints"], parts["imu"], parts["status"], parts.get("odom")
    index = {n: i for i, n in enumerate(js.name)}
    order = [index[n] for n in robot.joint_names]
    q = np.asarray(js.position, float)[order]
    v = np.asarray(js.velocity, float)[order] if len(js.velocity) else np.zeros(len(order))
    quat = np.array([imu.orientation.x, imu.orientation.y, imu.orientation.z, imu.orientation.w])
    q_full = np.concatenate([np.zeros(3), quat, q])
    feet = {}
    for foot in FEET:
        w = parts[foot].wrench
        f_s = np.array([w.force.x, w.force.y, w.force.z])
        t_s = np.array([w.torque.x, w.torque.y, w.torque.z])
        p_rel, R_sole = robot.sole_pose(q_full, foot)  # base at the origin, oriented by the IMU
        feet[foot] = FootMeasurement(R_sole @ f_s, R_sole @ t_s, f_s, t_s, R_sole, np.asarray(p_rel, float))
    zmp = np.array([parts["zmp"].point.x, parts["zmp"].point.y])
    pelvis = None
    if odom is not None:
        pp = odom.pose.pose.position
        pelvis = np.array([pp.x, pp.y, pp.z])
    return Measurement(
        time=status.sim_time_s, q_joints=q, v_joints=v, imu_quat=quat,
        imu_gyro=np.array([imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z]),
        imu_acc=np.array([imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z]),
        feet=feet, contact={"left": status.left_foot_contact, "right": status.right_foot_contact}, zmp=zmp,
        pelvis_position=pelvis, fallen=status.fell, fall_reason=status.fall_reason, zmp_margin=status.zmp_margin_m,
    )


def encode_command(q_cmd, v_cmd, joint_names, stamp) -> JointState:
    msg = JointState(name=list(joint_names), position=np.asarray(q_cmd, float).tolist(),
                     velocity=[] if v_cmd is None else np.asarray(v_cmd, float).tolist())
    msg.header.stamp = stamp
    return msg


def decode_command(msg: JointState, joint_names) -> tuple[np.ndarray, np.ndarray | None]:
    if list(msg.name) != list(joint_names):
        index = {n: i for i, n in enumerate(msg.name)}
        missing = [n for n in joint_names if n not in index]
        if missing:
            raise ValueError(f"joint command lacks {len(missing)} joints, e.g. {missing[:3]}")
        order = [index[n] for n in joint_names]
    else:
        order = slice(None)
    q = np.asarray(msg.position, float)[order]
    v = np.asarray(msg.velocity, float)[order] if len(msg.velocity) == len(msg.name) else None
    if not np.all(np.isfinite(q)):
        raise ValueError("joint command has non-finite positions")
    return q, v
