"""Online balance controllers (paper Sec. V), pure Python (numpy + pinocchio, no ROS)."""

from .controller import CONTROLLERS, DEFAULT_GAINS, BalanceController, load_gains
from .foot_impedance import FootImpedance, desired_normal_forces
from .orientation_pi import OrientationPI
from .pelvis_zmp import PelvisZmpController

__all__ = ["BalanceController", "load_gains", "DEFAULT_GAINS", "CONTROLLERS", "PelvisZmpController",
           "OrientationPI", "FootImpedance", "desired_normal_forces"]
