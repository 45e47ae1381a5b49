"""retarget_ros: human motion capture to dynamically stable humanoid motion (Kim et al., KIST).

Algorithm modules in this package import numpy/scipy/pinocchio/mujoco only; ROS lives in
``retarget_ros.nodes`` and ``retarget_ros.tools``.
"""

__version__ = "0.1.0"
