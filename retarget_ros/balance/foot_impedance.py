"""Foot-landing impedance control on the measured foot wrench (after Park 2001).

Per foot, a virtual mass-spring-damper between the planned foot pose and the commanded one::

    M z'' + B z' + K z = F_meas - F_des          (z: upward offset of the foot target, m)
    M_r a'' + B_r a' + K_r a = tau_meas - tau_des  (optional, a = sole roll/pitch offset, rad)

``F_meas`` is the measured ground reaction normal force on the foot (+ up) and ``F_des`` the
force the plan expects: 0 for a swing foot, the weight for a single stance foot, and in double
support the weight split by the desired ZMP between the soles. The BalanceController feeds the
force error only while the foot is planned in swing and for ``landing_window_s`` after its planned
touch-down; after that window the offset the landing found is *held* through the stance (the
foot stays where it met the ground: an early/late ground is absorbed, not pushed through), and
it returns to the plan through the spring in the next swing (F_meas = F_des = 0 there). In
stance the force error is not fed back: force-difference feedback through the leg length tilts
a compliant robot further towards the overloaded foot (measured in MuJoCo: a lateral push got
worse). A foot that lands early (or hits
harder than planned) sees F_meas > F_des and yields upwards, then returns to the plan through
the spring: the landing impact is absorbed. In stance the same law shares the load as planned.
Sign check (unit test): a constant excess force gives the static offset (F_meas - F_des)/K > 0.

Swing compliance (``swing_stiffness`` / ``swing_damping``, not in the paper; None: the landing's
K and B): while a foot is planned in swing its height spring is softer, so a contact the plan did
not expect lifts the foot instead of loading it. The CMU modern dance's gliding left foot
(4.65-5.2 s) is planned 0-4 mm above the floor, then up to 14 mm under it (the ankle pitch at its
limit): with K = 30000 N/m the simulated G1 stood on it (443 N at 4.83 s, more than on the stance
foot) and fell over its toe. Measured with 5000 N/m / 600 N s/m (bench_real_clips, fall time
median over 200/250/333 Hz, before -> after): G1 modern dance 5.86 -> 6.44 s (open loop 6.09 s),
salsa 1.95 -> 1.98 s; Talos salsa 1.67 -> 2.04 s, modern 6.22 -> 6.18 s; the demo clip measured
inside G1 99.8 -> 99.9 %, Talos 99.6 -> 99.2 %; FunctionalWalk (falls at 0.7 s either way).
The walk preset keeps the stiff spring: soft, its G1 walk's measured ZMP went 89.8 -> 69.6 %
inside and the Talos fell at 5 of 5 rates (2 before).

The state is integrated semi-implicitly (velocity first) at the control period; offsets are
clamped to +-``max_offset`` / +-``max_angle``. Roll/pitch compliance (``rotational``) makes the
ankle yield to its torque about the sole centre (tau_des = 0); off by default because in double
support the ankle torques are what places the ZMP.

Stance ankle compliance (``stance_rotational``, not in the paper, off by default): the same
roll/pitch law keeps running through the stance, on the torque error against the torque of the
planned centre of pressure (single support: the desired ZMP; double support: the sole centre, as
the paper's ZMP lies on the line between them), so a position-controlled ankle cannot push the
foot onto an edge. Measured on FunctionalWalk (Talos, walk preset): a stance-ankle tracking error
of 0.02 rad gave ~100 Nm, more than the foot's 1200 N x 0.105 m; the sole rocked on its toe edge
at ~28 Hz (normal force 0 <-> 1400 N).
"""

from __future__ import annotations

import numpy as np

from ..footprint import DOUBLE, LEFT, RIGHT

FEET = ("left", "right")


def desired_normal_forces(weight: float, support: int, zmp_xy, left_xy, right_xy) -> dict:
    """Planned normal force per foot from the support phase and the desired ZMP."""
    if support == LEFT:
        return {"left": weight, "right": 0.0}
    if support == RIGHT:
        return {"left": 0.0, "right": weight}
    if support == DOUBLE:
        l, r = np.asarray(left_xy, float)[:2], np.asarray(right_xy, float)[:2]
        d = l - r
        n = float(d @ d)
        a = 0.5 if n < 1e-12 or not np.all(np.isfinite(zmp_xy)) else float(np.clip((np.asarray(zmp_xy)[:2] - r) @ d / n, 0.0, 1.0))
        return {"left": a * weight, "right": (1.0 - a) * weight}
    return {"left": 0.0, "right": 0.0}


class _MSD:
    def __init__(self, M, B, K, limit):
        self.M, self.B, self.K, self.limit = float(M), float(B), float(K), float(limit)
        self.x = 0.0
        self.v = 0.0

    def step(self, dt, f, K=None, B=None):
        """One tick with force ``f``; ``K``, ``B``: this tick's stiffness and damping (None: the own)."""
        K = self.K if K is None else K
        B = self.B if B is None else B
        # damping implicit (unconditionally stable for any B), spring explicit
        self.v = (self.v + dt * (f - K * self.x) / self.M) / (1.0 + dt * B / self.M)
        self.x += self.v * dt
        if abs(self.x) > self.limit:
            self.x = float(np.clip(self.x, -self.limit, self.limit))
            self.v = 0.0
        return self.x


class FootImpedance:
    def __init__(self, mass=10.0, damping=1500.0, stiffness=30000.0, max_offset=0.02, rotational=False,
                 rot_inertia=0.5, rot_damping=30.0, rot_stiffness=300.0, max_angle=0.1, landing_window_s=0.3,
                 stance_rotational=False, swing_stiffness=None, swing_damping=None):
        self.params = dict(mass=mass, damping=damping, stiffness=stiffness, max_offset=max_offset, rotational=rotational,
                           rot_inertia=rot_inertia, rot_damping=rot_damping, rot_stiffness=rot_stiffness, max_angle=max_angle)
        # the height spring of a foot planned in swing (None: the landing's): see the module doc
        self.swing_gains = (None if swing_stiffness is None else float(swing_stiffness),
                            None if swing_damping is None else float(swing_damping))
        self.rotational = bool(rotational)
        self.stance_rotational = bool(stance_rotational)
        self.reset()

    def reset(self) -> None:
        p = self.params
        self.z = {f: _MSD(p["mass"], p["damping"], p["stiffness"], p["max_offset"]) for f in FEET}
        self.rot = {f: [_MSD(p["rot_inertia"], p["rot_damping"], p["rot_stiffness"], p["max_angle"]) for _ in range(2)] for f in FEET}
        self.last = {}

    def update(self, dt: float, force_measured: dict, force_desired: dict, torque_measured: dict | None = None,
               hold: dict | None = None, torque_desired: dict | None = None, swinging: dict | None = None) -> dict:
        """Returns per foot (dz (m, up), droll, dpitch (rad, about the sole x/y axes)).

        ``force_measured``/``force_desired``: foot -> normal force (N). ``torque_measured``: foot
        -> sole-frame torque (3,) about the sole centre (for the rotational part). ``hold``: foot ->
        True to keep that foot's offsets unchanged this tick (with ``stance_rotational`` only the
        height is held: the sole keeps yielding to ``torque_measured - torque_desired``, foot ->
        (roll, pitch) torque of the planned centre of pressure; None: 0). ``swinging``: foot -> True
        while it is planned in swing (its height spring is then swing_stiffness / swing_damping).
        """
        out = {}
        for f in FEET:
            t_des = np.zeros(2) if torque_desired is None else np.asarray(torque_desired[f], float)[:2]
            if hold and hold.get(f):  # stance after the landing: keep the offset the landing found
                self.z[f].v = 0.0
                if self.stance_rotational and torque_measured is not None:
                    t = np.asarray(torque_measured[f], float)
                    out[f] = (self.z[f].x, self.rot[f][0].step(dt, float(t[0] - t_des[0])),
                              self.rot[f][1].step(dt, float(t[1] - t_des[1])))
                    continue
                for r in self.rot[f]:
                    r.v = 0.0
                out[f] = (self.z[f].x, self.rot[f][0].x, self.rot[f][1].x)
                continue
            K, B = self.swing_gains if swinging and swinging.get(f) else (None, None)
            dz = self.z[f].step(dt, float(force_measured[f]) - float(force_desired[f]), K, B)
            dr = dp = 0.0
            if (self.rotational or self.stance_rotational) and torque_measured is not None:
                t = np.asarray(torque_measured[f], float)
                # yield to the torque: a positive torque about x (ground pushing the foot to roll +)
                dr = self.rot[f][0].step(dt, float(t[0] - t_des[0]))
                dp = self.rot[f][1].step(dt, float(t[1] - t_des[1]))
            out[f] = (dz, dr, dp)
        self.last = {"offsets": out, "force_error": {f: float(force_measured[f]) - float(force_desired[f]) for f in FEET}}
        return out
