"""MuJoCo simulation of a RobotModel (no ROS): see :mod:`retarget_ros.sim.mujoco_robot`."""

from .mujoco_robot import FootWrench, SimRobot, SimState, zmp_from_foot_wrenches

__all__ = ["SimRobot", "SimState", "FootWrench", "zmp_from_foot_wrenches"]
