"""Upper-body mapping (paper Sec. III-A, after Kim et al.): torso, head and arms.

* Torso (waist) joints: the actor's torso orientation relative to the pelvis; head joints: the
  actor's head orientation relative to the torso (orientation-only damped least squares, bounded).
* Arms: the arm is scaled by ``ratio = robot.arm_length / human arm length`` (shoulder-elbow +
  elbow-wrist). Targets, expressed in the torso frame (robot torso frame == actor torso frame):
  wrist position ``shoulder_r + ratio (wrist_h - shoulder_h)``, elbow position
  ``shoulder_r + upper_arm_r * unit(elbow_h - shoulder_h)`` (the upper-arm direction) and the hand
  orientation (actor hand rotation; the robot hand point frame is set up in the robot YAML with
  ``hand_rpy`` so its axes match the actor hand convention). ``shoulder_r`` is the robot shoulder
  point at the zero arm pose (fixed in the torso frame).
* Per-frame optimisation: a few damped Gauss-Newton steps, each a small box-constrained least
  squares (active set) under joint position limits and velocity limits as per-frame bounds
  ``q_prev +- v_max dt`` (``dt`` = time between solved knots), warm-started from the previous knot.
* The discrete solutions are joined by a cubic spline (scipy CubicSpline) evaluated at every frame
  (knots at up to ``knot_rate_hz``), which gives positions and velocities. Spline overshoots beyond
  a position limit are clipped and COUNTED (``spline_clipped``); where the spline between knots
  would exceed a velocity limit, a forward pass limits the per-frame step to ``v_max dt`` and
  COUNTS the entries (``spline_velocity_clamped``, usually a few, tiny). With knots at every frame
  (rate <= ``knot_rate_hz``) the velocity bounds hold by construction.

Weights: wrist position 1 (per m), elbow 0.5 (per m), hand orientation 0.01 (per rad: the hand
orientation gives way first when the wrist cannot meet both), joint-step
regularisation ``damping`` and a proximal term ``smoothing`` on the change from the previous knot
(keeps redundant / near-singular arms from chattering between knots).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline
from scipy.linalg.lapack import dgesv

from .chain_batch import batch_chain
from .robot_model import RobotModel


@dataclass
class UpperBodyOptions:
    w_wrist: float = 1.0
    w_elbow: float = 0.5
    w_hand_rot: float = 0.01
    w_orient: float = 1.0  # torso / head orientation
    damping: float = 1e-4  # Levenberg damping of each Gauss-Newton step
    smoothing: float = 1e-3  # proximal weight on the change from the previous knot (per rad^2)
    iterations: int = 3  # Gauss-Newton steps per knot (warm-started)
    first_iterations: int = 30
    knot_rate_hz: float = 60.0  # solve at most this often, spline in between
    velocity_limits: bool = True
    velocity_margin: float = 0.85  # per-knot bound uses this fraction of v_max (spline overshoot room)


@dataclass
class HumanUpperBody:
    """Actor upper-body inputs (world frame). Sides 'left' / 'right'."""

    shoulder: dict[str, np.ndarray]  # (T,3)
    elbow: dict[str, np.ndarray]
    wrist: dict[str, np.ndarray]
    hand_R: dict[str, np.ndarray] | None  # (T,3,3) or None (no hand orientation)
    pelvis_R: np.ndarray  # (T,3,3)
    torso_R: np.ndarray  # (T,3,3)
    head_R: np.ndarray | None = None
    arm_length: float | None = None  # m; None: median over the clip


@dataclass
class UpperBodyResult:
    q: dict[str, np.ndarray]  # group ('left','right','torso','head') -> (T, n)
    joint_ids: dict[str, np.ndarray]  # group -> indices in robot.joint_names
    wrist_target: dict[str, np.ndarray] = field(default_factory=dict)  # (T,3) torso frame
    wrist_error: dict[str, np.ndarray] = field(default_factory=dict)  # (T,) m, after the spline
    ratio: float = 1.0
    spline_clipped: int = 0  # (frame, joint) entries of the spline clipped to a position limit
    spline_velocity_clamped: int = 0  # entries moved to respect v_max between knots
    knots: int = 0


def _box_ls(H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """min 1/2 x'Hx - g'x  s.t. lo <= x <= hi  (small dense; fix violated bounds, re-solve)."""
    x = dgesv(H, g)[2]  # np.linalg.solve's LAPACK routine, without its per-call checks
    viol = (x < lo) | (x > hi)
    if not viol.any():
        return x
    fixed = np.zeros(len(g), bool)
    for _ in range(len(g)):
        fixed |= viol
        x = np.minimum(np.maximum(x, lo), hi)
        f = ~fixed
        if not f.any():
            break
        Hf = H[f]
        x[f] = dgesv(Hf[:, f], g[f] - Hf[:, fixed] @ x[fixed])[2]
        viol = ((x < lo) | (x > hi)) & f
        if not viol.any():
            break
    return np.minimum(np.maximum(x, lo), hi)


def _orientation_solve(chain, key, R_t, q, lo, hi, iters, damping):
    # straight on pinocchio in the chain's universe frame, as _arm_solve
    bc = batch_chain(chain)
    model, data, fid = bc.model, bc.data, bc.frame_ids[key]
    if bc.root is not None:
        R_t = bc.root.rotation.T @ R_t
    reg = damping * np.eye(chain.n)
    for _ in range(iters):
        pin.computeJointJacobians(model, data, q)
        e = pin.log3(R_t @ pin.updateFramePlacement(model, data, fid).rotation.T)
        if np.dot(e, e) < 1e-10:
            break
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[3:]
        q = q + _box_ls(J.T @ J + reg, J.T @ e, lo - q, hi - q)
    return q


def _arm_solve(chain, w_t, e_t, R_t, q, lo, hi, iters, o: UpperBodyOptions, smoothing: float):
    # straight on pinocchio (a private Data, the chain's universe frame): the targets move to that
    # frame once, which leaves every residual, H and g as they are in the chain's root frame. The
    # weighted residuals (wrist, elbow, hand rotation) and their Jacobian rows are stacked, so H
    # and g are one product each: numpy's call overhead on these small arrays is most of the cost
    bc = batch_chain(chain)
    model, data = bc.model, bc.data
    fw, fe, fh = bc.frame_ids["wrist"], bc.frame_ids["elbow"], bc.frame_ids["hand"]
    if bc.root is not None:
        w_t, e_t = bc.root.actInv(w_t), bc.root.actInv(e_t)
        R_t = None if R_t is None else bc.root.rotation.T @ R_t
    hand = R_t is not None and o.w_hand_rot > 0
    reg, w_rows, w_col = _arm_constants(chain.n, o.damping + smoothing, o.w_wrist, o.w_elbow,
                                        o.w_hand_rot if hand else None)
    q_prev = q.copy()  # proximal term: stay near the previous knot (smooth, no chattering)
    place, jac, LWA = pin.updateFramePlacement, pin.getFrameJacobian, pin.LOCAL_WORLD_ALIGNED
    for _ in range(iters):
        pin.computeJointJacobians(model, data, q)
        parts = [w_t - place(model, data, fw).translation, e_t - place(model, data, fe).translation]
        rows = [jac(model, data, fw, LWA)[:3], jac(model, data, fe, LWA)[:3]]
        if hand:
            parts.append(pin.log3(R_t.dot(place(model, data, fh).rotation.T)))
            rows.append(jac(model, data, fh, LWA)[3:])
        r = np.concatenate(parts) * w_rows
        A = np.concatenate(rows) * w_col  # np.vstack's values, minus its per-call wrapping
        if r.dot(r) < 1e-12:
            break
        At = A.T
        g = At.dot(r)
        if smoothing:
            g -= smoothing * (q - q_prev)
        q = q + _box_ls(At.dot(A) + reg, g, lo - q, hi - q)
    return q


@lru_cache(maxsize=None)
def _arm_constants(n: int, reg: float, w_wrist: float, w_elbow: float, w_hand_rot: float | None):
    """_arm_solve's fixed arrays (read only): the regularisation reg I, the residual weights as a
    row (wrist, elbow[, hand rotation] x 3) and as a column."""
    w = [w_wrist] * 3 + [w_elbow] * 3 + ([] if w_hand_rot is None else [w_hand_rot] * 3)
    w = np.array(w)
    return reg * np.eye(n), w, w[:, None]


def human_arm_length(h: HumanUpperBody) -> float:
    lens = []
    for s in ("left", "right"):
        ua = np.linalg.norm(h.elbow[s] - h.shoulder[s], axis=1)
        fa = np.linalg.norm(h.wrist[s] - h.elbow[s], axis=1)
        lens.append(np.nanmedian(ua) + np.nanmedian(fa))
    return float(np.mean(lens))


def _velocity_pass(q: np.ndarray, step: np.ndarray) -> int:
    """In place: limit |q[t] - q[t-1]| to ``step`` from the first frame that exceeds it; returns
    the number of (frame, joint) entries changed."""
    d = np.abs(np.diff(q, axis=0)) > step * (1 + 1e-9)
    if not d.any():
        return 0
    t0 = int(np.flatnonzero(d.any(axis=1))[0]) + 1
    n = 0
    for t in range(t0, len(q)):
        lo, hi = q[t - 1] - step, q[t - 1] + step
        bad = (q[t] < lo) | (q[t] > hi)
        if bad.any():
            n += int(bad.sum())
            q[t] = np.minimum(np.maximum(q[t], lo), hi)
    return n


def map_upper_body(human: HumanUpperBody, robot: RobotModel, rate_hz: float,
                   options: UpperBodyOptions | None = None, q_start: np.ndarray | None = None) -> UpperBodyResult:
    """Torso, head and arm joint trajectories (T, n) per group, see the module docstring."""
    o = options or UpperBodyOptions()
    T = len(human.torso_R)
    q0 = robot.q_joints_initial() if q_start is None else np.asarray(q_start, float)
    stride = max(1, int(np.ceil(rate_hz / o.knot_rate_hz - 1e-9)))
    knots = np.arange(0, T, stride)
    if knots[-1] != T - 1:
        knots = np.append(knots, T - 1)
    K = len(knots)
    dt_k = np.diff(knots) / rate_hz
    L_h = human.arm_length or human_arm_length(human)
    ratio = robot.arm_length / L_h
    groups: dict[str, tuple] = {}
    sol: dict[str, np.ndarray] = {}
    res = UpperBodyResult({}, {}, ratio=ratio, knots=K)

    def bounds(chain, q_prev, k):
        lo, hi = chain.q_lower, chain.q_upper
        if o.velocity_limits and k > 0:
            step = o.velocity_margin * chain.v_max * dt_k[k - 1]
            lo = np.maximum(lo, np.minimum(q_prev - step, hi))
            hi = np.minimum(hi, np.maximum(q_prev + step, lo))
        return lo, hi

    # ---- torso (relative to the pelvis) and head (relative to the torso)
    def track_orientation(key: str, joint_names, frame: str, R_rel: np.ndarray) -> None:
        """The chain's frame follows R_rel (T,3,3) times its zero-pose orientation, knot by knot."""
        ch = robot.chain(joint_names, {key: frame}, key=key)
        ch.fk(np.zeros(ch.n))
        R_n = ch.pose(key)[1]
        q = q0[ch.idx].copy()
        out = np.empty((K, ch.n))
        for k, t in enumerate(knots):
            lo, hi = bounds(ch, q, k)
            q = _orientation_solve(ch, key, R_rel[t] @ R_n, q, lo, hi, o.first_iterations if k == 0 else o.iterations,
                                   o.damping)
            out[k] = q
        sol[key] = out
        groups[key] = (ch, key)

    if len(robot.torso_joint_names):
        track_orientation("torso", robot.torso_joint_names, robot.torso_frame,
                          np.einsum("tji,tjk->tik", human.pelvis_R, human.torso_R))  # pelvis^T torso
    if len(robot.head_joint_names) and human.head_R is not None:
        track_orientation("head", robot.head_joint_names, robot.head_frame,
                          np.einsum("tji,tjk->tik", human.torso_R, human.head_R))

    # ---- arms in the torso frame
    RtT = np.transpose(human.torso_R, (0, 2, 1))
    for side in robot.arm_joint_names:
        ch = robot.arm_chain(side)
        ch.fk(np.zeros(ch.n))
        sh_r = ch.position("shoulder")
        ua = robot.upper_arm_length
        v_w = np.einsum("tij,tj->ti", RtT, human.wrist[side] - human.shoulder[side]) * ratio
        v_e = np.einsum("tij,tj->ti", RtT, human.elbow[side] - human.shoulder[side])
        v_e = ua * v_e / np.maximum(np.linalg.norm(v_e, axis=1, keepdims=True), 1e-9)
        w_t = sh_r + v_w
        e_t = sh_r + v_e
        R_hand = None
        if human.hand_R is not None and human.hand_R.get(side) is not None:
            R_hand = np.einsum("tij,tjk->tik", RtT, human.hand_R[side])
        q = q0[ch.idx].copy()
        out = np.empty((K, ch.n))
        for k, t in enumerate(knots):
            lo, hi = bounds(ch, q, k)
            q = _arm_solve(ch, w_t[t], e_t[t], None if R_hand is None else R_hand[t], q, lo, hi,
                           o.first_iterations if k == 0 else o.iterations, o, 0.0 if k == 0 else o.smoothing)
            out[k] = q
        sol[side] = out
        groups[side] = (ch, None)
        res.wrist_target[side] = w_t

    # ---- spline to all frames
    t_all = np.arange(T) / rate_hz
    t_k = knots / rate_hz
    clipped = 0
    vclamped = 0
    for g, (ch, _) in groups.items():
        if K >= 2 and stride > 1:
            q_all = CubicSpline(t_k, sol[g], axis=0, bc_type="natural" if K > 3 else "not-a-knot")(t_all)
        else:
            q_all = sol[g] if K == T else np.repeat(sol[g], T, axis=0)[:T]
        over = (q_all < ch.q_lower - 1e-9) | (q_all > ch.q_upper + 1e-9)
        clipped += int(over.sum())
        q_all = np.clip(q_all, ch.q_lower, ch.q_upper)
        if o.velocity_limits and stride > 1 and T > 1:
            vclamped += _velocity_pass(q_all, ch.v_max / rate_hz)
        res.q[g] = q_all
        res.joint_ids[g] = ch.idx
    res.spline_clipped = clipped
    res.spline_velocity_clamped = vclamped
    # wrist error after the spline (torso frame)
    for side in robot.arm_joint_names:
        wrist, _ = batch_chain(robot.arm_chain(side)).pose(res.q[side], "wrist")
        res.wrist_error[side] = np.linalg.norm(wrist - res.wrist_target[side], axis=1)
    return res
