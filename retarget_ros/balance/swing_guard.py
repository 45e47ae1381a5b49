"""Swing-foot height guard (not in the paper): keeps a swing sole as high above the floor as the
plan has it, measured in the simulated robot rather than in the plan.

The leg IK places the swing sole relative to the pelvis as if the stance foot stood flat where it
was planned. When the stance foot tips onto its toe edge (the CoM ahead of the plan) the whole
robot rotates about that edge and carries the swing foot down with it: on FunctionalWalk (Talos)
the right swing sole hit the floor 0.1 s before its planned touch-down, 15 mm below its planned
height, and the impact (2400 N) stopped the robot.

Measurement (what a real robot has): the IMU orientation and the leg joint encoders give both
soles' corners relative to the pelvis in world-aligned axes; the lowest corner of the loaded
stance sole is taken to be on the floor (z = 0). That gives the swing sole's lowest corner
height ``h_meas``; the planned one is ``h_plan`` (the planned sole pose). The guard integrates
the shortfall into an upward raise of the swing target, ``r' = (h_plan - h_meas) / filter_tau``,
kept within [0, ``max_raise``]: it never lowers a foot below its plan, and the measured sole
converges to the planned height. Outside a planned single support (the foot landed, or the stance
foot is unloaded) the raise returns to 0 with the time constant ``release_tau`` (a slow release:
the landing impedance sees the landing, not a stomp).
"""

from __future__ import annotations

import numpy as np

from ..footprint import FEET


class SwingGuard:
    def __init__(self, max_raise: float = 0.05, filter_tau: float = 0.02, release_tau: float = 0.1):
        self.max_raise = float(max_raise)
        self.filter_tau = float(filter_tau)
        self.release_tau = float(release_tau)
        self.reset()

    def reset(self) -> None:
        self.raise_m = {f: 0.0 for f in FEET}
        self.last = {}

    def update(self, dt: float, swing: str | None, h_plan: float = 0.0, h_meas: float = 0.0) -> dict:
        """One tick. ``swing``: the foot planned in swing during a single support (None: none);
        ``h_plan``/``h_meas``: its planned and measured lowest-corner height (m). Returns foot ->
        upward raise of its target (m)."""
        for f in FEET:
            if f == swing:
                rate = (h_plan - h_meas) / max(self.filter_tau, dt)
                self.raise_m[f] = float(np.clip(self.raise_m[f] + rate * dt, 0.0, self.max_raise))
            else:
                self.raise_m[f] *= 1.0 - dt / (self.release_tau + dt)
        self.last = {"swing": swing, "height_planned": h_plan, "height_measured": h_meas, "raise": dict(self.raise_m)}
        return dict(self.raise_m)
