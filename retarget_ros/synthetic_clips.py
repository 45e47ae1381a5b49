"""Building blocks of the synthetic robot clips the tests and benches use (standing on fixed feet)."""

from __future__ import annotations

import numpy as np

from .footprint import DOUBLE, FEET, LEFT, RIGHT, Footprint
from .robot_motion import RobotMotion
from .support_polygon import matrix_to_quat
from .zmp_trajectory import ZmpTrajectory


def ramped_sine(t: np.ndarray, amplitude: float, frequency_hz: float, ramp_s: float) -> np.ndarray:
    """amplitude sin(2 pi f t), faded in and out (half cosine) over ``ramp_s`` at both ends."""
    ramp = np.clip(np.minimum(t, t[-1] - t) / max(ramp_s, 1e-9), 0.0, 1.0)
    return amplitude * (0.5 - 0.5 * np.cos(np.pi * ramp)) * np.sin(2 * np.pi * frequency_hz * t)


def fixed_feet_motion(robot, rate_hz: float, q_joints: np.ndarray, pelvis_position: np.ndarray, zmp_xy: np.ndarray,
                      zmp_method: str, clip: str, *, feet_q: np.ndarray | None = None, support: int = DOUBLE,
                      **fields) -> RobotMotion:
    """A RobotMotion whose soles stay where the configuration ``feet_q`` (default the robot's
    initial pose) puts them, with that pose's pelvis orientation, one support code in every
    frame and a footprint for each foot it names. ``fields``: more RobotMotion fields (com, ...)."""
    q0 = robot.q_initial() if feet_q is None else np.asarray(feet_q, float)
    T = len(q_joints)
    soles = {f: robot.sole_pose(q0, f) for f in FEET}
    down = {"left": bool(support & LEFT), "right": bool(support & RIGHT)}
    footprints = [Footprint(f, 0, T - 1, soles[f][0], float(np.arctan2(soles[f][1][1, 0], soles[f][1][0, 0])))
                  for f in FEET if down[f]]
    feet = {}
    for f in FEET:
        feet[f"{f}_foot_position"] = np.tile(soles[f][0], (T, 1))
        feet[f"{f}_foot_quat"] = np.tile(matrix_to_quat(soles[f][1]), (T, 1))
    return RobotMotion(robot=robot.name, rate_hz=rate_hz, joint_names=list(robot.joint_names),
                       q_joints=np.asarray(q_joints, float), pelvis_position=np.asarray(pelvis_position, float),
                       pelvis_quat=np.tile(q0[3:7], (T, 1)), support=np.full(T, support, np.int8),
                       zmp_desired=ZmpTrajectory(np.asarray(zmp_xy, float), rate_hz, zmp_method),
                       footprints=footprints, clip=clip, **feet, **fields)
