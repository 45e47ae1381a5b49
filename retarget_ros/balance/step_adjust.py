"""Foot placement from the capture point (not in the paper; an extension, off by default).

A robot whose stance sole rolls onto its edge (the G1 sole is 5 cm wide) cannot be caught by
moving the pelvis over that foot: it has to step where it is falling. In a planned single support
the swing foot's target is shifted by the capture-point error

    d_xi = (p - p_d) + (v - v_d) / omega,     omega = sqrt(g / z_com),

(``p``: the estimated pelvis position, ``v`` its low-passed rate, ``_d`` the plan's), scaled by
``gain``, limited to ``max_shift`` (m) and, with ``lateral_only``, projected on the pelvis's lateral
axis (measured, walk preset: forward and lateral G1 no fall at 10 of 10 control rates, measured
ZMP inside 90-93 %, Talos 3 of 5; lateral only G1 10 of 10 at 80-86 %, Talos 1 of 5; gain 0.5
about the same, 1.5 worse); the shift ramps in over the first ``ramp`` of the swing (smoothstep of the swing's
progress, from the foot's own offset at lift-off) and is kept when the foot lands. The plan is
then continued from where the feet are: each foot carries its offset (xy) through its stance, and
the pelvis and the desired ZMP take the offset of the support, blended between the two feet in a
double support as the desired ZMP moves from one sole to the other. Every part of the controller
(pelvis estimate, pelvis-ZMP term, leg IK) works in that shifted plan.
"""

from __future__ import annotations

import numpy as np

from ..filters import RateFilter
from ..footprint import FEET, FOOT_BIT, single_support
from ..support_phases import runs


def swing_progress(support: np.ndarray) -> dict:
    """foot -> (T,) progress of its planned swings, 0 at lift-off to 1 at touch-down (NaN in stance)."""
    support = np.asarray(support)
    out = {}
    for f, bit in FOOT_BIT.items():
        prog = np.full(len(support), np.nan)
        for a, b in runs((support & bit) == 0):
            prog[a:b + 1] = (np.arange(a, b + 1) - a + 1) / (b - a + 2)
        out[f] = prog
    return out


class StepAdjust:
    def __init__(self, gain: float = 1.0, max_shift: float = 0.08, lateral_only: bool = False, ramp: float = 0.5,
                 velocity_filter_tau: float = 0.05, freeze_after: float = 0.8):
        self.gain = float(gain)
        self.max_shift = float(max_shift)
        self.lateral_only = bool(lateral_only)
        self.ramp = max(float(ramp), 1e-3)
        self.pelvis_rate = RateFilter(velocity_filter_tau)
        self.freeze_after = float(freeze_after)
        self.reset()

    def reset(self) -> None:
        self.offset = {f: np.zeros(2) for f in FEET}
        self._lift_offset = {f: np.zeros(2) for f in FEET}
        self._swinging = {f: False for f in FEET}
        self.pelvis_rate.reset()
        self._support_last = -1
        self.last: dict = {}

    def body_offset(self, zmp_xy: np.ndarray, sole_left: np.ndarray, sole_right: np.ndarray) -> np.ndarray:
        """The offset of the support: the feet's offsets blended by where the desired ZMP lies on
        the segment from the left to the right sole (single support: on its sole's centre)."""
        d = sole_right[:2] - sole_left[:2]
        lam = float(np.clip(np.dot(zmp_xy - sole_left[:2], d) / max(float(d @ d), 1e-12), 0.0, 1.0))
        return (1.0 - lam) * self.offset["left"] + lam * self.offset["right"]

    def update(self, dt: float, support: int, progress: dict, pelvis_meas_xy, pelvis_des_xy, pelvis_vel_des_xy,
               omega: float, pelvis_yaw: float) -> None:
        """One tick: the swing foot's offset from the capture-point error (planned single support)."""
        p = np.asarray(pelvis_meas_xy, float)
        if int(support) != self._support_last:
            # the estimate jumps where its loaded feet change: the rate restarts from the plan's
            self.pelvis_rate.reset(pelvis_vel_des_xy)
            self._support_last = int(support)
        v = self.pelvis_rate.update(dt, p)
        err = p - np.asarray(pelvis_des_xy, float) + (v - np.asarray(pelvis_vel_des_xy, float)) / omega
        if self.lateral_only:
            lat = np.array([-np.sin(pelvis_yaw), np.cos(pelvis_yaw)])
            err = lat * float(err @ lat)
        shift = self.gain * err
        n = float(np.linalg.norm(shift))
        if n > self.max_shift:
            shift *= self.max_shift / n
        for f in FEET:
            swinging = np.isfinite(progress[f])
            if swinging and not self._swinging[f]:
                self._lift_offset[f] = self.offset[f].copy()
            self._swinging[f] = swinging
        feet = single_support(support)
        if feet is not None:
            stance, swing = feet
            if self._swinging[swing] and progress[swing] <= self.freeze_after:
                s = float(np.clip(progress[swing] / self.ramp, 0.0, 1.0))
                w = s * s * (3.0 - 2.0 * s)
                target = self.offset[stance] + shift
                self.offset[swing] = (1.0 - w) * self._lift_offset[swing] + w * target
        self.last = {"capture_error": err, "shift": shift, "offsets": {f: self.offset[f].copy() for f in FEET}}
