"""Pelvis height the legs can follow: a feasible band per frame and a smooth path inside it.

Not in the paper (Eq. 5 maps the pelvis height by K alone); needed because a robot with flat
feet cannot do what the actor does with a rising heel or a deep squat. Per frame and leg, with
the foot pose and the pelvis xy/orientation given, the pelvis height is bounded:

* above, by the reach: the hip-to-ankle distance may not exceed the distance at the knee's
  straight limit plus ``knee_margin`` (a knee driven into its straight limit stops dead, which
  is a single-frame spike of thousands of rad/s^2 and metres of multibody-ZMP error);
* below, by the knee's flexion limit, and (stance feet, flat on the floor) by the ankle: the
  shank's forward/backward lean relative to the foot within the ankle pitch range and its
  sideways lean within the ankle roll range, both less ``ankle_margin``.

The lean model treats the leg as hip point -> knee -> ankle point with the hip and the ankle
(pitch then roll) acting as spherical joints: exact for legs whose hip axes intersect and whose
ankle axes intersect, within a few mm / degrees for the G1's offset axes (the leg IK after this
is exact; the bounds only keep the path away from the limits). The knee bend follows from the
hip-ankle distance (law of cosines), the shank lean is the lean of the hip-ankle line plus the
shank's angle to that line.

The path (:func:`plan_pelvis_height`) is a bounded linear least-squares problem: stay near the
desired height (Eqs. 3-5), the departure from it with small vertical acceleration, inside the band; where the band is
empty (no height satisfies both legs) it is replaced by its midpoint and the frame counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.optimize import lsq_linear

from .robot_model import RobotModel


@dataclass(frozen=True)
class LegGeometry:
    hip_in_pelvis: np.ndarray  # (3,) hip centre in the pelvis (chain root) frame
    ankle_in_sole: np.ndarray  # (3,) ankle joint centre in the sole frame
    thigh: float  # m, hip centre -> knee axis
    shank: float  # m, knee axis -> ankle centre
    knee_straight: float  # rad, |flexion| at the straight-side limit (>= 0)
    knee_flexed: float  # rad, |flexion| at the flexed-side limit
    lean_forward_max: float  # rad, shank lean forward over the foot the ankle pitch allows
    lean_backward_max: float  # rad
    lean_side_max: float  # rad, sideways lean the ankle roll allows (either side)


def leg_geometry(robot: RobotModel, foot: str) -> LegGeometry:
    """The leg's lengths and limits for the band, from the chain at its zero pose. The knee is
    the chain's 4th joint and the ankle pitch/roll its 5th/6th (hip three, knee, ankle two: the
    six-joint leg RobotModel requires)."""
    ch = robot.leg_chain(foot)
    q0 = np.zeros(ch.n)
    ch.fk(q0)
    hip = ch.position("hip")
    knee = ch.joint_origin(3)
    ankle = ch.joint_origin(4)
    sole_p, sole_R = ch.pose("sole")
    # sign of the ankle pitch that lifts the toe (= shank leaning forward over a flat foot)
    q1 = q0.copy()
    q1[4] = 0.1
    ch.fk(q1)
    _, R1 = ch.pose("sole")
    toe_up = float(R1[:, 0] @ np.array([0.0, 0.0, 1.0])) > 0.0
    lo, hi = ch.q_lower, ch.q_upper
    fwd, back = (hi[4], -lo[4]) if toe_up else (-lo[4], hi[4])
    k_lo, k_hi = lo[3], hi[3]
    flex_sign = 1.0 if abs(k_hi) >= abs(k_lo) else -1.0  # the side with the large range bends
    straight = max(0.0, flex_sign * (k_lo if flex_sign > 0 else k_hi))
    flexed = abs(k_hi if flex_sign > 0 else k_lo)
    ch.fk(q0)
    return LegGeometry(hip_in_pelvis=hip.copy(), ankle_in_sole=sole_R.T @ (ankle - sole_p),
                       thigh=float(np.linalg.norm(knee - hip)), shank=float(np.linalg.norm(ankle - knee)),
                       knee_straight=float(straight), knee_flexed=float(flexed),
                       lean_forward_max=float(max(fwd, 0.0)), lean_backward_max=float(max(back, 0.0)),
                       lean_side_max=float(min(abs(lo[5]), abs(hi[5]))))


def _hip_ankle_distance(g: LegGeometry, knee: float) -> float:
    return float(np.sqrt(g.thigh ** 2 + g.shank ** 2 + 2 * g.thigh * g.shank * np.cos(knee)))


@dataclass
class HeightBand:
    low: np.ndarray  # (T,) lowest pelvis z the constraints allow (-inf: none)
    high: np.ndarray  # (T,) highest
    empty: np.ndarray  # (T,) bool: low > high (no height satisfies every leg)


def height_band(robot: RobotModel, pelvis_xy: np.ndarray, pelvis_R: np.ndarray, foot_pos: dict, foot_R: dict,
                stance: dict, z_range: tuple[float, float], *, knee_margin: float = 0.25, ankle_margin: float = 0.08,
                samples: int = 121) -> HeightBand:
    """Feasible pelvis heights per frame (see the module doc). ``stance[foot]`` (T,) bool: only
    stance legs bound the height (a swing foot may tilt and give way).
    Heights are searched on ``samples`` levels over ``z_range`` (m)."""
    T = len(pelvis_xy)
    z = np.linspace(z_range[0], z_range[1], samples)
    ok = np.ones((T, samples), bool)
    for f in foot_pos:
        g = leg_geometry(robot, f)
        d_max = _hip_ankle_distance(g, g.knee_straight + knee_margin)
        d_min = _hip_ankle_distance(g, g.knee_flexed - knee_margin)
        Rf = np.asarray(foot_R[f], float)
        ankle = np.asarray(foot_pos[f], float) + np.einsum("tij,j->ti", Rf, g.ankle_in_sole)
        hip_xy_off = np.einsum("tij,j->ti", pelvis_R, g.hip_in_pelvis)  # (T,3): hip - pelvis
        hip = np.empty((T, samples, 3))
        hip[:, :, :2] = (pelvis_xy + hip_xy_off[:, :2])[:, None, :]
        hip[:, :, 2] = z[None, :] + hip_xy_off[:, 2:3]
        v_world = hip - ankle[:, None, :]
        d = np.linalg.norm(v_world, axis=2)
        st = np.asarray(stance[f], bool)
        # a swing foot's path may give way (the swing leg ends at the nearest reachable pose and
        # is smoothed after), so only the stance legs bound the height
        leg_ok = ~st[:, None] | ((d <= d_max) & (d >= d_min))
        if st.any():
            v = np.einsum("tji,tsj->tsi", Rf, v_world)  # in the foot frame
            side = np.arctan2(v[..., 1], v[..., 2])
            along = np.arctan2(v[..., 0], np.hypot(v[..., 1], v[..., 2]))
            cos_knee = np.clip((d ** 2 - g.thigh ** 2 - g.shank ** 2) / (2 * g.thigh * g.shank), -1.0, 1.0)
            sin_knee = np.sqrt(1.0 - cos_knee ** 2)
            # the shank leans forward of the hip-ankle line by the angle opposite the thigh
            shank_to_line = np.arcsin(np.clip(g.thigh * sin_knee / np.maximum(d, 1e-9), -1.0, 1.0))
            lean = along + shank_to_line
            lean_ok = ((lean <= g.lean_forward_max - ankle_margin) & (lean >= -(g.lean_backward_max - ankle_margin))
                       & (np.abs(side) <= g.lean_side_max - ankle_margin))
            leg_ok &= np.where(st[:, None], lean_ok, True)
        ok &= leg_ok
    low = np.full(T, -np.inf)
    high = np.full(T, np.inf)
    empty = ~ok.any(axis=1)
    has = ~empty
    # the band as the hull of the allowed levels (they form one interval for these monotone bounds)
    first = np.argmax(ok, axis=1)
    last = samples - 1 - np.argmax(ok[:, ::-1], axis=1)
    low[has] = np.where(first[has] > 0, z[first[has]], -np.inf)
    high[has] = np.where(last[has] < samples - 1, z[last[has]], np.inf)
    if empty.any():
        # the level where the legs are least out of bounds is not known from a boolean grid: take
        # the closest feasible levels of the neighbouring frames (filled by the caller's midpoint)
        low[empty] = np.nan
        high[empty] = np.nan
    return HeightBand(low, high, empty)


def plan_pelvis_height(z_desired: np.ndarray, band: HeightBand, rate_hz: float, *, position_tol_m: float = 0.01,
                       accel_tol: float = 1.5) -> tuple[np.ndarray, int]:
    """Pelvis z (T,) near ``z_desired`` (deviations weighted 1/position_tol_m), the deviation
    with small vertical acceleration (weighted 1/accel_tol, m/s^2), inside ``band``. Frames with an empty band take
    the band of their nearest non-empty neighbours' midpoint. Returns (z, frames with an empty band)."""
    z_des = np.asarray(z_desired, float)
    T = len(z_des)
    low, high = band.low.copy(), band.high.copy()
    n_empty = int(band.empty.sum())
    if n_empty:
        idx = np.arange(T)
        good = ~band.empty
        if not good.any():
            return z_des.copy(), n_empty
        mid = np.where(np.isfinite(low) & np.isfinite(high), 0.5 * (low + high),
                       np.where(np.isfinite(low), low, np.where(np.isfinite(high), high, z_des)))
        fill = np.interp(idx[~good], idx[good], mid[good])
        low[~good] = fill - 1e-4
        high[~good] = fill + 1e-4
    if T < 3:
        return np.clip(z_des, low, high), n_empty
    dt2 = rate_hz * rate_hz
    eye = sp.identity(T, format="csr") / position_tol_m
    d2 = sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(T - 2, T), format="csr") * (dt2 / accel_tol)
    A = sp.vstack([eye, d2], format="csr")
    b = np.concatenate([z_des / position_tol_m, d2 @ z_des])  # the correction's acceleration, not the path's
    lo = np.where(np.isfinite(low), low, -np.inf)
    hi = np.where(np.isfinite(high), high, np.inf)
    bad = lo > hi
    lo[bad] = hi[bad] = 0.5 * (lo[bad] + hi[bad])
    hi = np.maximum(hi, lo + 1e-6)  # lsq_linear wants lo < hi strictly (a one-level band)
    x0 = np.clip(z_des, lo, hi)
    res = lsq_linear(A, b, bounds=(lo, hi), method="trf", lsmr_tol="auto", tol=1e-8, max_iter=200)
    z = res.x if res.status >= 0 else x0
    return np.clip(z, lo, hi), n_empty


__all__ = ["LegGeometry", "leg_geometry", "HeightBand", "height_band", "plan_pelvis_height"]
