"""Online balance controllers (paper Sec. V), pure Python (numpy + pinocchio, no ROS)."""

from .controller import CONTROLLERS, EXTENSIONS, BalanceController, default_gains, load_gains, open_loop
from .foot_impedance import FootImpedance, desired_normal_forces
from .orientation_pi import OrientationPI
from .pelvis_zmp import PelvisZmpController

__all__ = ["BalanceController", "load_gains", "default_gains", "open_loop", "CONTROLLERS", "EXTENSIONS", "PelvisZmpController",
           "OrientationPI", "FootImpedance", "desired_normal_forces"]
