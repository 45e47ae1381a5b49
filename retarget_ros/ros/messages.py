"""Conversions between the algorithm types and ROS messages (the only place that knows both).

Nodes stay thin: they call these to turn messages into MocapMotion / RobotMotion and back.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Point, Pose, Quaternion
from retarget_msgs.msg import ClipInfo, ForcePlate, Footprint as FootprintMsg, MocapFrame, RobotMotion as RobotMotionMsg
from trajectory_msgs.msg import JointTrajectoryPoint

from ..footprint import Footprint
from ..motion import MocapMotion
from ..robot_motion import RobotMotion
from ..zmp_trajectory import ZmpTrajectory

NAN = float("nan")


def time_msg(seconds: float) -> Time:
    sec = math.floor(seconds)
    return Time(sec=int(sec), nanosec=int(round((seconds - sec) * 1e9)) % 1_000_000_000)


def to_seconds(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def point(xyz) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


def points(array: np.ndarray) -> list[Point]:
    return [Point(x=x, y=y, z=z) for x, y, z in np.asarray(array, float).reshape(-1, 3).tolist()]


def points_array(msgs) -> np.ndarray:
    return np.array([(p.x, p.y, p.z) for p in msgs], float).reshape(-1, 3)


def poses(positions: np.ndarray, quats_xyzw: np.ndarray) -> list[Pose]:
    out = []
    for p, q in zip(np.asarray(positions, float).tolist(), np.asarray(quats_xyzw, float).tolist()):
        out.append(Pose(position=Point(x=p[0], y=p[1], z=p[2]), orientation=Quaternion(x=q[0], y=q[1], z=q[2], w=q[3])))
    return out


def poses_arrays(msgs) -> tuple[np.ndarray, np.ndarray]:
    pos = np.array([(m.position.x, m.position.y, m.position.z) for m in msgs], float).reshape(-1, 3)
    quat = np.array([(m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w) for m in msgs], float).reshape(-1, 4)
    return pos, quat


# --- mocap -----------------------------------------------------------------------------------

def clip_info_msg(motion: MocapMotion, clip_id: str, event: int, stamp_s: float = 0.0) -> ClipInfo:
    msg = ClipInfo()
    msg.header.stamp = time_msg(stamp_s)
    msg.header.frame_id = "world"
    msg.event = event
    msg.clip_id = clip_id
    msg.source_file = motion.source
    msg.terms = motion.terms
    msg.frame_rate_hz = float(motion.rate_hz)
    msg.frame_count = motion.frame_count
    msg.subject_mass_kg = NAN if motion.subject_mass_kg is None else float(motion.subject_mass_kg)
    msg.subject_height_m = NAN if motion.subject_height_m is None else float(motion.subject_height_m)
    msg.has_force_plates = motion.has_force_plates
    msg.point_names = list(motion.point_names)
    index = {n: i for i, n in enumerate(motion.point_names)}
    bones = [(index[a], index[b]) for a, b in motion.bones if a in index and b in index]
    msg.bone_parent = [a for a, _ in bones]
    msg.bone_child = [b for _, b in bones]
    return msg


def mocap_frame_msgs(motion: MocapMotion, clip_id: str, start_s: float = 0.0) -> list[MocapFrame]:
    """Every frame of a motion as messages stamped start_s + i / rate."""
    net = motion.net_cop() if motion.has_force_plates else None
    out = []
    for i in range(motion.frame_count):
        msg = MocapFrame()
        msg.header.stamp = time_msg(start_s + i / motion.rate_hz)
        msg.header.frame_id = "world"
        msg.clip_id = clip_id
        msg.frame_index = i
        msg.kind = motion.kind
        msg.point_names = motion.point_names
        msg.points = points(motion.positions[i])
        for plate in motion.force_plates:
            fp = ForcePlate(name=plate.name, loaded=bool(plate.loaded()[i]))
            fp.force.x, fp.force.y, fp.force.z = (float(v) for v in plate.force[i])
            fp.moment.x, fp.moment.y, fp.moment.z = (float(v) for v in plate.moment[i])
            fp.center_of_pressure = point(plate.cop[i])
            msg.plates.append(fp)
        msg.net_center_of_pressure = point(net[i] if net is not None else (NAN, NAN, NAN))
        out.append(msg)
    return out


class MocapFrameBuffer:
    """Accumulates MocapFrame messages of one clip into arrays (for nodes that need the whole clip)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self, info: ClipInfo | None = None, clip_id: str | None = None) -> None:
        self.info = info
        self.clip_id = info.clip_id if info is not None else clip_id
        self.last_index = -1
        self.point_names: list[str] | None = None
        self.kind = "markers"
        self.frames: list[np.ndarray] = []
        self.cops: list[np.ndarray] = []
        self.stamps: list[float] = []

    def add(self, msg: MocapFrame) -> None:
        names = list(msg.point_names)
        if self.point_names is None:
            self.point_names = names
            self.kind = msg.kind
        elif names != self.point_names:
            raise ValueError(f"frame {msg.frame_index}: point names changed within clip '{msg.clip_id}'")
        self.frames.append(points_array(msg.points))
        self.last_index = msg.frame_index
        c = msg.net_center_of_pressure
        self.cops.append(np.array([c.x, c.y, c.z]))
        self.stamps.append(to_seconds(msg.header.stamp))

    def __len__(self) -> int:
        return len(self.frames)

    def continues(self, msg: MocapFrame) -> bool:
        """Whether ``msg`` belongs to this take (same clip, later frame); a player restarted on
        the same clip starts a new take at a lower frame index."""
        return msg.clip_id == self.clip_id and msg.frame_index > self.last_index

    def motion(self) -> MocapMotion:
        info = self.info
        rate = info.frame_rate_hz if info is not None and info.frame_rate_hz > 0 else _rate_from(self.stamps)
        mass = info.subject_mass_kg if info is not None and math.isfinite(info.subject_mass_kg) else None
        height = info.subject_height_m if info is not None and math.isfinite(info.subject_height_m) else None
        names = self.point_names or []
        bones = []
        if info is not None and info.point_names:
            bones = [(info.point_names[a], info.point_names[b]) for a, b in zip(info.bone_parent, info.bone_child)]
        return MocapMotion(names, np.stack(self.frames) if self.frames else np.zeros((0, len(names), 3)), rate,
                           self.kind, info.source_file if info else "", info.terms if info else "", mass, height,
                           bones=bones)

    def net_cop(self) -> np.ndarray:
        return np.stack(self.cops) if self.cops else np.zeros((0, 3))


def _rate_from(stamps: list[float]) -> float:
    if len(stamps) < 2:
        return 100.0
    return 1.0 / float(np.median(np.diff(stamps)))


# --- robot motion ----------------------------------------------------------------------------

def robot_motion_msg(motion: RobotMotion, stamp_s: float = 0.0) -> RobotMotionMsg:
    msg = RobotMotionMsg()
    msg.header.stamp = time_msg(stamp_s)
    msg.header.frame_id = "world"
    msg.clip_id = motion.clip
    msg.robot = motion.robot
    msg.rate_hz = float(motion.rate_hz)
    msg.joints.joint_names = list(motion.joint_names)
    for i, q in enumerate(motion.q_joints):
        t = i / motion.rate_hz
        sec = math.floor(t)
        msg.joints.points.append(JointTrajectoryPoint(positions=q.tolist(), time_from_start=Duration(sec=int(sec), nanosec=int((t - sec) * 1e9))))
    msg.pelvis = poses(motion.pelvis_position, motion.pelvis_quat)
    msg.left_foot = poses(motion.left_foot_position, motion.left_foot_quat)
    msg.right_foot = poses(motion.right_foot_position, motion.right_foot_quat)
    msg.support = np.asarray(motion.support, np.uint8).tobytes()
    for f in motion.footprints:
        msg.footprints.append(FootprintMsg(foot=FootprintMsg.LEFT if f.foot == "left" else FootprintMsg.RIGHT,
                                           start_frame=int(f.start_frame), end_frame=int(f.end_frame),
                                           position=point(f.position), yaw=float(f.yaw)))
    msg.zmp_desired = points(motion.zmp_desired.points3())
    msg.zmp_method = motion.zmp_desired.method
    if motion.actor_pelvis_scaled is not None:
        msg.actor_pelvis_scaled = points(motion.actor_pelvis_scaled)
    if motion.com is not None:
        msg.com = points(motion.com)
    if motion.com_desired is not None:
        msg.com_desired = points(motion.com_desired)
    if motion.zmp_planned is not None:
        msg.zmp_planned = points(motion.zmp_planned.points3())
    return msg


def robot_motion_from_msg(msg: RobotMotionMsg) -> RobotMotion:
    """Raises ValueError naming the field when the arrays disagree (callers turn it into a status)."""
    rate = float(msg.rate_hz)
    if not rate > 0:
        raise ValueError(f"rate_hz must be positive, got {rate}")
    names = list(msg.joints.joint_names)
    n = len(msg.joints.points)
    q = np.full((n, len(names)), np.nan)
    for i, p in enumerate(msg.joints.points):
        if len(p.positions) != len(names):
            raise ValueError(f"joints.points[{i}] has {len(p.positions)} positions for {len(names)} joint names")
        q[i] = p.positions
    pelvis_p, pelvis_q = poses_arrays(msg.pelvis)
    lf_p, lf_q = poses_arrays(msg.left_foot)
    rf_p, rf_q = poses_arrays(msg.right_foot)
    support = np.frombuffer(bytes(msg.support), np.uint8).astype(np.int8) if len(msg.support) else np.zeros(0, np.int8)
    zmp = points_array(msg.zmp_desired)
    for field, count in (("pelvis", len(pelvis_p)), ("left_foot", len(lf_p)), ("right_foot", len(rf_p)),
                         ("support", len(support)), ("zmp_desired", len(zmp))):
        if count != n:
            raise ValueError(f"{field} has {count} frames but joints has {n}")
    fps = [Footprint("left" if f.foot == FootprintMsg.LEFT else "right", f.start_frame, f.end_frame,
                     (f.position.x, f.position.y, f.position.z), f.yaw) for f in msg.footprints]
    optional_fields = {}
    for field in ("actor_pelvis_scaled", "com", "com_desired", "zmp_planned"):
        values = getattr(msg, field, ())  # com_desired: absent in run bags recorded before it
        if len(values) not in (0, n):
            raise ValueError(f"{field} has {len(values)} frames but joints has {n} (empty or one per frame)")
        optional_fields[field] = points_array(values) if len(values) else None
    planned = optional_fields.pop("zmp_planned")
    return RobotMotion(
        robot=msg.robot, rate_hz=rate, joint_names=names, q_joints=q, pelvis_position=pelvis_p, pelvis_quat=pelvis_q,
        left_foot_position=lf_p, left_foot_quat=lf_q, right_foot_position=rf_p, right_foot_quat=rf_q, support=support,
        zmp_desired=ZmpTrajectory(zmp[:, :2], rate, msg.zmp_method, float(zmp[0, 2]) if n else 0.0), footprints=fps,
        **optional_fields, zmp_planned=None if planned is None else ZmpTrajectory(planned[:, :2], rate, "multibody"), clip=msg.clip_id,
    )
