"""Pelvis-ZMP controller (paper Eq. 13, after the CoM-ZMP controller of Choi et al. 2007).

Per horizontal axis i = x, y::

    u_i   = qdot_i^d - s * k_p,i e_p,i + k_q,i e_q,i
    e_p,i = p_i^d - p_i      (desired - measured ZMP)
    e_q,i = q_i^d - q_i      (desired - measured pelvis position)

``u`` is a pelvis velocity command; it is integrated into the commanded pelvis position
``q_cmd = q^d + offset`` (the controller state is ``offset``, ``offset_dot = u - qdot^d``).

Sign ``s`` (``zmp_sign``) and gains
-----------------------------------
``s = +1`` is the paper's form (``-k_p e_p``). Model: on a stiff position-controlled robot the
pelvis (~CoM) follows the command, ``c ~ q_cmd``, and the ZMP obeys the cart-table relation
``p = c - c''/omega^2 + d`` (omega^2 = g / z_c, ``d`` a constant ZMP disturbance: model error,
external force). The ``e_q`` term then acts on ``offset`` (``q ~ q^d + offset``)::

    s=+1:  (k_p/omega^2) o'' + o' + (k_q - k_p) o = k_p d
           stable iff k_q > k_p > 0; the ZMP term adds the damping (k_p/omega^2 o'') that the
           pelvis-position loop lacks; static ZMP error grows to d k_q / (k_q - k_p)
    s=-1:  (with the measured ZMP low-pass filtered, time constant tau)
           (tau - k_p/omega^2) o'' + (1 + k_q tau) o' + (k_q + k_p) o = -k_p d
           stable iff tau > k_p / omega^2; static ZMP error cut to d k_q / (k_q + k_p)

(Choi's published conditions k_p > omega, 0 < k_q < omega come from a different closed-loop
model; with c' = u they do not hold, hence the gain condition used here: k_q > k_p.)

Measured in MuJoCo (G1, Talos; test_balance, default sim gains, see the numbers there):

* ``s = +1`` (default, k_p = 2, k_q = 4 1/s): the dynamic behaviour improves - the fast k_q
  loop makes the pelvis follow its plan through the joint compliance and the ZMP term damps the
  lateral rocking: 3 cm / 0.5 Hz sway ZMP rms G1 9.2 -> 7.2 mm, Talos 30.7 -> 21.0 mm; after a
  60 N x 0.2 s trunk push 63 -> 38 mm (G1); single steps that topple the open-loop robot are
  performed (with the other two controllers). Pure pelvis feedback (k_p = 0) is unstable (Talos
  falls), which is the role of the ZMP term. A *static* ZMP offset is amplified as the model
  predicts (standing, desired ZMP moved 15 mm: final error 21 mm open loop -> 36 mm).
* ``s = -1`` (k_p = 0.3, k_q = 0.1): removes static ZMP offsets (21 -> 11 mm in the same step
  test) but must stay slow: k_p >= 1 excites the ankle-compliance pitch mode of G1, and in the
  dynamic sway and after pushes it is worse than open loop.

Near the support edge the measured ZMP saturates (tipping, rocking from foot to foot) and the
linear model fails; the BalanceController can hold the offset there (``edge_margin`` > 0,
``edge_action``). Off by default (``edge_margin`` 0, was 5 mm): on the CMU dance the hold froze
the controller for the 2 s a pushed robot took to tip over (measured ZMP at the edge the whole
time). With it off (G1, first 5 s of the modern dance, 20 N x 0.2 s lateral / 30 N forward
trunk pushes at 2 s): both survived, both fell with the hold and open loop; Talos, same clip,
undisturbed: measured ZMP inside 94.8 -> 97.9 %, RMS 101 -> 61 mm (open loop falls at 2.1 s).
The offset is limited to ``max_offset`` and its rate to ``max_speed``.

``zmp_ramp_s`` (not in the paper; walk preset 0.25 s, default 0 = off) scales the ZMP term
linearly from 0 to 1 over that time after the first tick. A clip entered mid-stride (perform's
moving start) has no settle hold: the first contacts give transient ZMP readings (FunctionalWalk
G1: filtered e_p -163 mm at 0.05 s), the term saturated at ``max_speed`` and pushed the pelvis
23 mm forward in 0.1 s; the robot left the double support ~0.2 m/s too fast and tipped on the
toe edge. Measured with the walk preset (median fall time over 7 control rates 200..333 Hz):
G1 1.18 -> 2.02 s, Talos 2.03 -> 1.93 s alone, with ``foot_impedance.rotational`` G1 2.30 s,
Talos 2.47 s (see config/presets/walk.yaml). Ramping the pelvis-position term too was worse on
Talos (5 rates: 2.62 -> 1.91 s; G1 2.05 -> 2.14 s), so it is not an option.
"""

from __future__ import annotations

import numpy as np

from ..filters import RateFilter


class PelvisZmpController:
    def __init__(self, kp=(2.0, 2.0), kq=(4.0, 4.0), zmp_sign: float = 1.0, zmp_filter_tau: float = 0.1,
                 max_offset: float = 0.05, max_speed: float = 0.3, edge_margin: float = 0.0,
                 edge_action: str = "freeze", capture_point: bool = False, velocity_filter_tau: float = 0.03,
                 zmp_ramp_s: float = 0.0):
        self.kp = np.broadcast_to(np.asarray(kp, float), (2,)).copy()
        self.kq = np.broadcast_to(np.asarray(kq, float), (2,)).copy()
        self.sign = float(zmp_sign)
        self.tau = float(zmp_filter_tau)
        self.max_offset = float(max_offset)
        self.max_speed = float(max_speed)
        self.edge_margin = float(edge_margin)  # used by BalanceController (gating near the edge)
        self.edge_action = str(edge_action)
        self.capture_point = bool(capture_point)
        self.velocity_filter_tau = float(velocity_filter_tau)
        self.zmp_ramp_s = float(zmp_ramp_s)  # linear ramp-in of the ZMP term from the first tick
        self.omega: float | None = None  # sqrt(g / CoM height), set by the BalanceController
        self.reset()

    def reset(self) -> None:
        self.offset = np.zeros(2)
        self.zmp_filtered: np.ndarray | None = None
        self.zmp_desired_filtered: np.ndarray | None = None
        self.pelvis_rate = RateFilter(self.velocity_filter_tau)
        self.elapsed = 0.0  # s since the first update (for the ramp-in)
        self.last = {}

    @staticmethod
    def _ramp(elapsed: float, ramp_s: float) -> float:
        return 1.0 if ramp_s <= 0 else float(np.clip(elapsed / ramp_s, 0.0, 1.0))

    def measured_velocity(self, dt: float, pelvis_measured) -> np.ndarray:
        """Pelvis xy velocity by differences of the measured pelvis, first-order low-passed
        (``velocity_filter_tau``); zero until two measurements are in."""
        return self.pelvis_rate.update(dt, np.asarray(pelvis_measured, float)[:2])

    def update(self, dt: float, zmp_desired, zmp_measured, pelvis_desired, pelvis_measured, pelvis_velocity_desired=None):
        """One tick: returns the commanded pelvis xy (= pelvis_desired + offset).

        NaN measured ZMP (no load) holds the filters. ``pelvis_*`` are xy (2,). The desired and
        the measured ZMP pass the same first-order low-pass (``zmp_filter_tau``).
        """
        pd = np.asarray(zmp_desired, float)[:2]
        pm = np.asarray(zmp_measured, float)[:2]
        qd = np.asarray(pelvis_desired, float)[:2]
        qm = np.asarray(pelvis_measured, float)[:2]
        vd = np.zeros(2) if pelvis_velocity_desired is None else np.asarray(pelvis_velocity_desired, float)[:2]
        # the same low-pass on the desired and the measured ZMP: the filter lag cancels in e_p
        if np.all(np.isfinite(pm)) and np.all(np.isfinite(pd)):
            if self.zmp_filtered is None:
                self.zmp_filtered = pm.copy()
                self.zmp_desired_filtered = pd.copy()
            elif self.tau > 0:
                a = dt / (self.tau + dt)
                self.zmp_filtered += a * (pm - self.zmp_filtered)
                self.zmp_desired_filtered += a * (pd - self.zmp_desired_filtered)
            else:
                self.zmp_filtered, self.zmp_desired_filtered = pm.copy(), pd.copy()
        if self.zmp_filtered is None or not np.all(np.isfinite(pm)):
            e_p = np.zeros(2)
        else:
            e_p = self.zmp_desired_filtered - self.zmp_filtered
        e_q = qd - qm
        if self.capture_point and self.omega:
            # capture-point (DCM) error: a pelvis that is on plan but too fast will be off plan
            # by e_v/omega; the position loop then brakes it before the ZMP runs to the sole edge
            e_q = e_q + (vd - self.measured_velocity(dt, pelvis_measured)) / self.omega
        zmp_term = -self.sign * self.kp * e_p * self._ramp(self.elapsed, self.zmp_ramp_s)
        pelvis_term = self.kq * e_q
        self.elapsed += dt
        u = vd + zmp_term + pelvis_term
        off_dot = np.clip(u - vd, -self.max_speed, self.max_speed)
        self.offset = np.clip(self.offset + off_dot * dt, -self.max_offset, self.max_offset)
        self.last = {"e_p": e_p, "e_q": e_q, "zmp_term": zmp_term, "pelvis_term": pelvis_term, "u": u,
                     "offset": self.offset.copy()}
        return qd + self.offset
