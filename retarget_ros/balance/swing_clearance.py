"""Swing-sole floor clearance (not in the paper): the commanded swing sole is kept above the floor.

The plan can put a tilted swing sole's lowest corner under the floor: the actor slides a foot
over the floor, pointed (the CMU modern dance at 4.8-5.2 s: the G1's left toe planned up to 13 mm
into the floor for 0.35 s). The simulated robot then lands on that toe 0.3 s early, rolls onto it
and the stance foot unloads. Here the swing target is raised, before the leg IK, so that its
lowest corner is at least ``clearance_m x sin(pi x swing progress)`` above the floor (0 at lift-off
and touch-down, so the landing is where it was planned). After the planned touch-down a raise
still held (a landing planned under the floor: ground higher than planned) decays with
``release_tau`` instead of dropping the sole at once. The plan itself is unchanged; a foot the
plan holds higher is not touched.
"""

from __future__ import annotations

import numpy as np

from ..support_polygon import lowest_corner_z


class SwingClearance:
    def __init__(self, clearance_m: float = 0.0, release_tau: float = 0.1, ground_z: float = 0.0):
        self.clearance_m = float(clearance_m)
        self.release_tau = float(release_tau)
        self.ground_z = float(ground_z)
        self.reset()

    def reset(self) -> None:
        self.raise_m = {"left": 0.0, "right": 0.0}

    def raise_for(self, sole_pos: np.ndarray, sole_R: np.ndarray, progress: float, foot_length: float,
                  foot_width: float) -> float:
        """Upward offset (m, >= 0) for a swing sole target at ``progress`` (0..1) of its swing
        (stateless; NaN progress: not in a swing, 0)."""
        if not np.isfinite(progress):
            return 0.0
        want = self.ground_z + self.clearance_m * float(np.sin(np.pi * np.clip(progress, 0.0, 1.0)))
        low = float(lowest_corner_z(np.asarray(sole_pos, float)[None], np.asarray(sole_R, float)[None],
                                    foot_length, foot_width)[0])
        return max(0.0, want - low)

    def update(self, dt: float, foot: str, swinging: bool, sole_pos, sole_R, progress: float,
               foot_length: float, foot_width: float) -> float:
        """The raise of ``foot`` this tick: in a planned swing the one its target needs, after it
        the held raise decaying with release_tau."""
        if swinging:
            self.raise_m[foot] = self.raise_for(sole_pos, sole_R, progress, foot_length, foot_width)
        else:
            self.raise_m[foot] *= float(np.exp(-dt / self.release_tau)) if self.release_tau > 0 else 0.0
        return self.raise_m[foot]
