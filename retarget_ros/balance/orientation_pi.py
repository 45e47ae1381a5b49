"""Pelvis orientation PI controller (paper Eq. 14) on roll and pitch from the IMU.

    phi_ref = phi_d + k_P (phi_d - phi) + k_I * integral(phi_d - phi) dt

``phi_ref`` is the pelvis roll/pitch handed to the leg IK instead of ``phi_d``. Sign: if the
pelvis leans forward more than desired (phi > phi_d for pitch) the reference leans it back, so
the joint compliance that bent it (PD servo under gravity, link flexibility) is pre-compensated.
Convergence: the measured angle follows the reference with a droop ``delta`` (phi = phi_ref +
delta); with the measurement one tick old the error recursion is e[k+1] = -k_P e[k] - k_I dt
sum(e) - delta: stable for 0 <= k_P < 1 and small k_I dt; the integral removes the static droop.

Anti-windup: the integral is clamped to +-``max_integral`` (rad s) and not advanced when the
output correction is saturated at +-``max_correction`` (conditional integration).
Angles: roll about world x, pitch about y of the ZYX (yaw-pitch-roll) decomposition.
"""

from __future__ import annotations

import numpy as np


def quat_xyzw_to_rpy(q) -> np.ndarray:
    x, y, z, w = np.asarray(q, float) / np.linalg.norm(q)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def rpy_to_matrix(rpy) -> np.ndarray:
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def matrix_to_rpy(R) -> np.ndarray:
    R = np.asarray(R, float)
    return np.array([np.arctan2(R[2, 1], R[2, 2]), np.arcsin(np.clip(-R[2, 0], -1, 1)), np.arctan2(R[1, 0], R[0, 0])])


class OrientationPI:
    def __init__(self, kP=(0.3, 0.3), kI=(2.0, 2.0), max_integral: float = 0.1, max_correction: float = 0.15):
        self.kP = np.broadcast_to(np.asarray(kP, float), (2,)).copy()
        self.kI = np.broadcast_to(np.asarray(kI, float), (2,)).copy()
        self.max_integral = float(max_integral)
        self.max_correction = float(max_correction)
        self.reset()

    def reset(self) -> None:
        self.integral = np.zeros(2)
        self.last = {}

    def update(self, dt: float, rp_desired, rp_measured) -> np.ndarray:
        """(roll, pitch) desired and measured (rad) -> (roll, pitch) reference."""
        d = np.asarray(rp_desired, float)[:2]
        m = np.asarray(rp_measured, float)[:2]
        e = d - m
        corr = self.kP * e + self.kI * self.integral
        sat = np.abs(corr) >= self.max_correction
        # conditional integration: only when not saturated or when the error unwinds
        grow = ~sat | (np.sign(e) != np.sign(corr))
        self.integral = np.where(grow, np.clip(self.integral + e * dt, -self.max_integral, self.max_integral), self.integral)
        corr = np.clip(self.kP * e + self.kI * self.integral, -self.max_correction, self.max_correction)
        self.last = {"error": e, "correction": corr, "integral": self.integral.copy()}
        return d + corr
