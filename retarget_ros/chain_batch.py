"""Serial-chain kinematics and pose IK vectorised over frames (numpy), for whole trajectories.

:class:`BatchChain` is built from a :class:`~retarget_ros.robot_model.KinematicChain` (its reduced
pinocchio model gives each joint's fixed placement and revolute axis, the tracked frames'
placements and the constant root transform) and evaluates T configurations at once:
forward kinematics of the tracked frames (``pose``) and their geometric Jacobians (``jacobian``,
6 x n, [linear; angular], root-frame axes), both equal to ``KinematicChain.pose`` /
``KinematicChain.jacobian`` frame by frame.

:func:`solve_pose` is the per-frame Levenberg-Marquardt :func:`solve_pose_one` run on all
frames together: the same weighting (position 1, rotation ``rot_weight`` m/rad, optionally
per frame), the same adaptive damping, step rejection (up to 4 trials per iteration), 0.3 rad
step cap, projection on the joint limits and stopping rules, each frame with its own state; a
frame leaves the batch as soon as it has converged or stalled, and the last few go on one by one.
Python loops run over joints and iterations, never over many frames, which is what makes a trajectory of a thousand frames cheap.
Batched helpers for the same kind of work: ``log3``, ``exp3``, ``cross``, ``skew`` and ``box_ls``
(the box-constrained least squares of ``upper_body_ik._box_ls``, per row).

A BatchChain also holds a private pinocchio Data of the chain's model, for single-configuration
kernels that want pinocchio itself without disturbing the KinematicChain's cached state.
"""

from __future__ import annotations

from functools import lru_cache
from math import sqrt
from weakref import WeakKeyDictionary

import numpy as np
import pinocchio as pin
from scipy.linalg.lapack import dgesv  # np.linalg.solve's routine, minus its checks

from .errors import ConfigError
from .rowwise import row_max_abs, row_norm
from .small_solve import transposed

MAX_STEP = 0.3  # rad: largest joint change of one LM step
TRIALS = 4  # damping increases (x10) tried before an iteration gives up
HANDOFF_FRAMES = 8  # frames: solve_pose finishes this few still iterating one by one (solve_pose_one)
NEAR_PI = 1e-3  # rad: below pi - this the rotation axis comes from the skew part, above from the symmetric part


def log3(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) of rotation matrices (..., 3, 3), as ``pin.log3`` per matrix."""
    v = np.empty(R.shape[:-1])  # the skew part, filled in place (np.stack of the three costs twice as much)
    np.subtract(R[..., 2, 1], R[..., 1, 2], out=v[..., 0])
    np.subtract(R[..., 0, 2], R[..., 2, 0], out=v[..., 1])
    np.subtract(R[..., 1, 0], R[..., 0, 1], out=v[..., 2])
    tr = R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2]
    s2 = row_norm(v)  # 2 sin(theta)
    theta = np.arctan2(s2, tr - 1.0)  # accurate near 0, unlike arccos
    # theta / (2 sin theta), with its series near 0
    small = theta < 1e-4
    factor = np.where(small, 0.5 + theta * theta / 12.0, theta / np.where(small, 1.0, s2))
    out = v * factor[..., None]
    near_pi = theta > np.pi - NEAR_PI
    if near_pi.any():
        # sin(theta) ~ 0: the axis from the symmetric part (R + R^T)/2 - cos(theta) I = (1 - cos) a a^T
        Rn, vn, th = R[near_pi], v[near_pi], theta[near_pi]
        c = (tr[near_pi] - 1.0) / 2.0
        B = 0.5 * (Rn + np.swapaxes(Rn, -1, -2)) - c[:, None, None] * np.eye(3)
        k = np.argmax(np.einsum("tii->ti", B), axis=1)
        col = B[np.arange(len(k)), :, k]
        a = col / np.linalg.norm(col, axis=1, keepdims=True)
        a *= np.where(np.einsum("ti,ti->t", a, vn) < 0.0, -1.0, 1.0)[:, None]
        out[near_pi] = a * th[:, None]
    return out


class BatchChain:
    """The kinematics of a KinematicChain for T configurations at once (see the module doc).

    Joint j's rotation in its parent is ``placement_j * Rot(axis_j, q_j)``; written as
    ``A_j + sin(q_j) B_j + cos(q_j) C_j`` (Rodrigues with the placement folded in) a joint costs
    four (3T, 3) x (3, k) matrix products for all frames and a few elementwise operations.
    """

    def __init__(self, chain):
        model = chain.model
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))
        self.n = chain.n
        self.q_lower = chain.q_lower
        self.q_upper = chain.q_upper
        root = chain.root_from_universe  # universe -> chain root: every pose below is in the root frame
        self._R0 = root.rotation.copy()
        self._p0 = root.translation.copy()
        self._root_at_universe = bool(np.array_equal(self._R0, np.eye(3)) and not self._p0.any())
        # per joint A, B, C and [placement translation | placement rotation @ axis | 0] (4, 3, 3):
        # R_parent times each gives what the joint adds (see joint_frames)
        self._blocks = np.zeros((self.n, 4, 3, 3))
        for j in range(1, model.njoints):
            if model.parents[j] != j - 1:
                raise ConfigError(f"chain {chain.joint_names}: joint '{model.names[j]}' does not follow its predecessor")
            S = np.asarray(data.joints[j].S).reshape(6)
            if np.linalg.norm(S[:3]) > 1e-12 or abs(np.linalg.norm(S[3:]) - 1.0) > 1e-9:
                raise ConfigError(f"chain {chain.joint_names}: joint '{model.names[j]}' is not a revolute joint")
            a = S[3:]
            K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
            P = model.jointPlacements[j]
            Rp = P.rotation
            # Rot(a, q) = I + sin q K + (1 - cos q) K^2
            self._blocks[j - 1, :3] = (Rp @ (np.eye(3) + K @ K), Rp @ K, -Rp @ K @ K)
            self._blocks[j - 1, 3, :, :2] = np.column_stack([P.translation, Rp @ a])
        # for single configurations (solve_pose_one, upper_body_ik): pinocchio itself, on a private
        # Data so the KinematicChain's cached forward kinematics stay valid
        self.model = model
        self.data = model.createData()
        self.frame_ids = dict(chain.frame_ids)
        self.root = None if chain._root_is_identity else root
        # tracked frames: (index of the joint they hang from, 0 = the chain's fixed base;
        # placement as a (3, 4) block [rotation | translation])
        self.frames: dict[str, tuple[int, np.ndarray]] = {}
        for key, fid in chain.frame_ids.items():
            fr = model.frames[fid]
            parent = fr.parentJoint if hasattr(fr, "parentJoint") else fr.parent
            self.frames[key] = (int(parent), np.hstack([fr.placement.rotation, fr.placement.translation[:, None]]))

    # ---- kinematics ---------------------------------------------------------------------------

    def joint_frames(self, q: np.ndarray, upto: int | None = None, base: tuple | None = None) -> tuple[list, list, list]:
        """Rotations (T,3,3), origins (T,3) and axes (T,3) in the root frame for configurations
        ``q`` (T, n): of the chain base (index 0; no axis: None) and joints 1..upto (default all).
        ``base``: (R (T,3,3), p (T,3)), the root frame's pose per frame in another frame (e.g.
        the world): everything comes out in that frame instead."""
        q = np.asarray(q, float)
        T = len(q)
        upto = self.n if upto is None else upto
        if base is None:
            Rs, ps = [np.broadcast_to(self._R0, (T, 3, 3))], [np.broadcast_to(self._p0, (T, 3))]
        elif self._root_at_universe:  # products with the identity and a zero offset: skipped
            Rs, ps = [base[0]], [base[1]]
        else:
            Rs, ps = [base[0] @ self._R0], [base[1] + np.einsum("tij,j->ti", base[0], self._p0)]
        axes = [None]
        s, c = np.sin(q[:, :upto, None, None]), np.cos(q[:, :upto, None, None])
        for j in range(upto):
            # (3T, 3) x (3, 3) products (a fixed base: 3 x 3), the four blocks in one broadcast
            # call (a small batch's cost is mostly call overhead): much faster in numpy than
            # stacked 3 x 3 products, and each block's result contiguous
            R_parent = self._R0 if j == 0 and base is None else Rs[-1].reshape(-1, 3)
            XA, XB, XC, X = (R_parent @ self._blocks[j]).reshape(4, -1, 3, 3)
            R = s[:, j] * XB
            R += XA
            R += c[:, j] * XC
            Rs.append(R)
            ps.append(ps[-1] + X[:, :, 0])
            axes.append(X[:, :, 1] if len(X) == T else np.broadcast_to(X[:, :, 1], (T, 3)))
        return Rs, ps, axes

    def frame_pose(self, key: str, Rs: list, ps: list) -> tuple[np.ndarray, np.ndarray]:
        """(pos (T,3), R (T,3,3)) of a tracked frame from ``joint_frames``' output."""
        parent, block = self.frames[key]
        T = len(ps[parent])
        X = (Rs[parent].reshape(-1, 3) @ block).reshape(T, 3, 4)
        return ps[parent] + X[:, :, 3], X[:, :, :3]

    def pose(self, q: np.ndarray, key: str) -> tuple[np.ndarray, np.ndarray]:
        """(pos (T,3), R (T,3,3)) of a tracked frame in the root frame (``KinematicChain.pose``)."""
        frames = self.joint_frames(q, self.frames[key][0])
        return self.frame_pose(key, frames[0], frames[1])

    def frame_jacobian(self, key: str, frames: tuple[list, list, list], p_frame: np.ndarray,
                       out: np.ndarray | None = None) -> np.ndarray:
        """(T, 6, n) Jacobian [linear; angular] of a tracked frame at ``p_frame`` (T,3) from
        ``joint_frames``' output; into ``out`` (T, 6, n) if given (e.g. a view of a bigger one)."""
        _, ps, axes = frames
        k = self.frames[key][0]  # joints downstream of the frame do not move it
        if out is None:
            J = np.zeros((len(p_frame), 6, self.n))
        else:
            J = out
            J[:, :, k:] = 0.0
        if k:
            W = np.stack(axes[1:k + 1], axis=2)  # (T, 3, k): the joint axes
            D = p_frame[:, :, None] - np.stack(ps[1:k + 1], axis=2)  # joint origin -> frame
            J[:, 3:, :k] = W
            J[:, 0, :k] = W[:, 1] * D[:, 2] - W[:, 2] * D[:, 1]  # W x D
            J[:, 1, :k] = W[:, 2] * D[:, 0] - W[:, 0] * D[:, 2]
            J[:, 2, :k] = W[:, 0] * D[:, 1] - W[:, 1] * D[:, 0]
        return J

    def jacobian(self, q: np.ndarray, key: str) -> np.ndarray:
        """(T, 6, n) Jacobian of a tracked frame, root-frame axes (``KinematicChain.jacobian``)."""
        frames = self.joint_frames(q, self.frames[key][0])
        return self.frame_jacobian(key, frames, self.frame_pose(key, frames[0], frames[1])[0])


_BATCH: WeakKeyDictionary = WeakKeyDictionary()


def batch_chain(chain) -> BatchChain:
    """The (cached) BatchChain of a KinematicChain."""
    bc = _BATCH.get(chain)
    if bc is None:
        bc = _BATCH[chain] = BatchChain(chain)
    return bc


# --------------------------------------------------------------------------------------------
# Batched Levenberg-Marquardt pose IK
# --------------------------------------------------------------------------------------------

def pose_error(bc: BatchChain, key: str, p_t: np.ndarray, R_t: np.ndarray, q: np.ndarray,
               with_jacobian: bool = False):
    """(T, 6) [target - position; log3(R_target R^T)] of a tracked frame at ``q`` (T, n); with
    ``with_jacobian`` also its (T, 6, n) Jacobian there (one forward pass for both)."""
    frames = bc.joint_frames(q, bc.frames[key][0])
    p, R = bc.frame_pose(key, frames[0], frames[1])
    e = np.concatenate([p_t - p, log3(R_t @ np.swapaxes(R, -1, -2))], axis=1)
    return (e, bc.frame_jacobian(key, frames, p)) if with_jacobian else e


def _weighted_cost(e: np.ndarray, w: np.ndarray) -> np.ndarray:
    we = e * w
    return np.einsum("ti,ti->t", we, we)


def _norm3(v: np.ndarray) -> np.ndarray:
    return np.sqrt(np.einsum("ti,ti->t", v, v))


@lru_cache(maxsize=None)
def _lm_constants(n: int, damping: float, rot_weight: float) -> tuple[np.ndarray, ...]:
    """solve_pose_one's fixed arrays (read only): identity, damping term, error weights as a row
    and a column."""
    eye = np.eye(n)
    w = np.array([1.0, 1.0, 1.0, rot_weight, rot_weight, rot_weight])
    return eye, damping * eye, w, w[:, None]


def solve_pose_one(bc: BatchChain, key: str, p_t: np.ndarray, R_t: np.ndarray, q: np.ndarray, lo: np.ndarray,
                   hi: np.ndarray, tol_pos: float, tol_rot: float, max_iter: int, damping: float, rot_weight: float,
                   lam: float = 1e-4):
    """Levenberg-Marquardt for the full 6D pose of one frame of a chain (root-frame target),
    projected on the joint limits, from ``q`` with the damping ``lam``. A step that does not lower
    the weighted error is rejected and the damping raised, so unreachable targets end at the
    nearest reachable pose near the start instead of wandering to far-away configurations
    (solve_pose: the same for many frames at once). Returns ``(q, position error, rotation error,
    iterations)``. Written for speed, straight on pinocchio (the BatchChain's private Data): it is
    the leg IK's sequential kernel (a few microseconds of numpy call overhead per line and trial
    is most of its cost: hence the cached constants, local names and ``ndarray.dot``, which is
    faster than ``@`` on these small arrays)."""
    model, data, fid, root = bc.model, bc.data, bc.frame_ids[key], bc.root
    fk, place, log3, jacobian, LWA = (pin.forwardKinematics, pin.updateFramePlacement, pin.log3,
                                      pin.computeFrameJacobian, pin.LOCAL_WORLD_ALIGNED)
    eye, damp, w, w_col = _lm_constants(bc.n, float(damping), float(rot_weight))

    def pose_error(q):  # [target - position; log3(R_target R^T)] in the root frame
        fk(model, data, q)
        M = place(model, data, fid)
        if root is not None:
            M = root * M
        e = np.empty(6)  # filled in place: np.concatenate costs more than the two parts
        e[:3] = p_t - M.translation
        e[3:] = log3(R_t.dot(M.rotation.T))
        return e

    q = np.minimum(np.maximum(np.asarray(q, float), lo), hi)
    tol_p2, tol_r2 = tol_pos * tol_pos, tol_rot * tol_rot
    e = pose_error(q)
    we = w * e
    cost = float(we.dot(we))
    it = 0
    for it in range(max_iter):
        e_p, e_r = e[:3], e[3:]
        if e_p.dot(e_p) < tol_p2 and e_r.dot(e_r) < tol_r2:
            break
        J = jacobian(model, data, q, fid, LWA)
        if root is not None:
            J = np.vstack([root.rotation.dot(J[:3]), root.rotation.dot(J[3:])])
        J = J * w_col
        Jt = J.T
        JtJ = Jt.dot(J) + damp
        g = Jt.dot(we)
        accepted = False
        for _ in range(TRIALS):
            dq = dgesv(JtJ + lam * eye, g)[2]
            step = max(map(abs, dq.tolist()))  # np.abs(dq).max(), minus two numpy calls
            if step > MAX_STEP:
                dq *= MAX_STEP / step
            q_new = np.minimum(np.maximum(q + dq, lo), hi)
            e_new = pose_error(q_new)
            we_new = w * e_new
            c_new = float(we_new.dot(we_new))
            if c_new < cost:
                improved = cost - c_new
                q, e, we, cost = q_new, e_new, we_new, c_new
                lam = max(lam / 3.0, 1e-7)
                accepted = True
                break
            lam *= 10.0
        if not accepted or improved < 1e-12:
            break
    e_p, e_r = e[:3], e[3:]
    return q, sqrt(e_p.dot(e_p)), sqrt(e_r.dot(e_r)), it  # np.linalg.norm's arithmetic, minus its overhead


def solve_pose(bc: BatchChain, key: str, p_t: np.ndarray, R_t: np.ndarray, q0: np.ndarray, lo: np.ndarray,
               hi: np.ndarray, tol_pos: float, tol_rot: float, max_iter: int | np.ndarray, damping: float,
               rot_weight: float | np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pose IK of frame ``key`` for T root-frame targets (``p_t`` (T,3), ``R_t`` (T,3,3)) from
    seeds ``q0`` (T, n); ``max_iter`` and ``rot_weight`` (m/rad) a number or one per frame. Frame
    by frame the same iteration as ``solve_pose_one`` (which finishes the last HANDOFF_FRAMES
    frames still iterating); returns ``(q (T,n), position_error (T,), rotation_error (T,),
    iterations (T,) int)``, iterations counted as that function's ``it``."""
    q = np.clip(np.asarray(q0, float), lo, hi)
    T, n = q.shape
    max_iter = np.broadcast_to(np.asarray(max_iter, int), (T,))
    w = np.ones((T, 6))
    w[:, 3:] = np.broadcast_to(np.asarray(rot_weight, float), (T,))[:, None]
    e, J = pose_error(bc, key, p_t, R_t, q, with_jacobian=True)  # J: at q, kept for accepted steps
    cost = _weighted_cost(e, w)
    lam = np.full(T, 1e-4)
    its = np.maximum(max_iter - 1, 0)
    active = np.arange(T)
    eye = np.eye(n)
    handed = {}  # frame -> (position error, rotation error) of the frames finished by solve_pose_one
    for it in range(int(max_iter.max(initial=0))):
        a = active[max_iter[active] > it]
        done = (_norm3(e[a, :3]) < tol_pos) & (_norm3(e[a, 3:]) < tol_rot)
        its[a[done]] = it
        a = a[~done]
        if len(a) <= HANDOFF_FRAMES:
            # a batch iteration costs what ~15 frames' do one by one: the last few frames go on
            # with the per-frame kernel from where they are (the same iteration, state included)
            for i in a:
                q[i], ep_i, er_i, it_i = solve_pose_one(bc, key, p_t[i], R_t[i], q[i], lo, hi, tol_pos, tol_rot,
                                                        int(max_iter[i]) - it, damping, float(w[i, 3]), float(lam[i]))
                its[i] = it + it_i
                handed[i] = (ep_i, er_i)
            break
        Jw = J[a] * w[a, :, None]
        Jt = transposed(Jw)
        JtJ = Jt @ Jw
        g = np.einsum("tki,tk->ti", Jw, w[a] * e[a])
        improved = np.zeros(len(a))
        accepted = np.zeros(len(a), bool)
        pending = np.arange(len(a))  # positions in a still looking for a step that lowers the cost
        for _ in range(TRIALS):
            f = a[pending]
            dq = np.linalg.solve(JtJ[pending] + (lam[f] + damping)[:, None, None] * eye, g[pending][:, :, None])[:, :, 0]
            step = row_max_abs(dq)
            dq *= np.minimum(1.0, MAX_STEP / np.maximum(step, 1e-300))[:, None]
            q_new = np.clip(q[f] + dq, lo, hi)
            e_new, J_new = pose_error(bc, key, p_t[f], R_t[f], q_new, with_jacobian=True)
            c_new = _weighted_cost(e_new, w[f])
            ok = c_new < cost[f]
            fo = f[ok]
            improved[pending[ok]] = cost[fo] - c_new[ok]
            accepted[pending[ok]] = True
            q[fo], e[fo], cost[fo], J[fo] = q_new[ok], e_new[ok], c_new[ok], J_new[ok]
            lam[fo] = np.maximum(lam[fo] / 3.0, 1e-7)
            lam[f[~ok]] *= 10.0
            pending = pending[~ok]
            if not len(pending):
                break
        stop = ~accepted | (improved < 1e-12)
        its[a[stop]] = it
        active = a[~stop]
    ep, er = _norm3(e[:, :3]), _norm3(e[:, 3:])
    for i, (ep_i, er_i) in handed.items():
        ep[i], er[i] = ep_i, er_i
    return q, ep, er, its


# --------------------------------------------------------------------------------------------
# Small batched helpers
# --------------------------------------------------------------------------------------------

def exp3(w: np.ndarray) -> np.ndarray:
    """Rotation matrices (T,3,3) of rotation vectors (T,3), as ``pin.exp3`` per vector."""
    th = np.sqrt(np.einsum("ti,ti->t", w, w))
    small = th < 1e-6
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th * th / 6.0, np.sin(th) / safe)  # sin(th)/th
    b = np.where(small, 0.5 - th * th / 24.0, (1.0 - np.cos(th)) / (safe * safe))  # (1-cos th)/th^2
    K = skew(w)
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * (K @ K)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of (..., 3) arrays (broadcast), the same values, a few times faster on
    many small vectors."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def skew(v: np.ndarray) -> np.ndarray:
    """(T,3,3) cross-product matrices of (T,3) vectors."""
    K = np.zeros(v.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return K


def box_ls(H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per row: min 1/2 x'Hx - g'x s.t. lo <= x <= hi, for (T,n,n) H and (T,n) g, lo, hi; the
    active-set iteration of ``upper_body_ik._box_ls`` (fix the violated bounds, re-solve the
    free variables) on all rows at once: a fixed variable's row and column become the identity
    so every row keeps an n x n system."""
    x = np.linalg.solve(H, g[..., None])[..., 0]
    T, n = g.shape
    viol = (x < lo) | (x > hi)
    fixed = np.zeros((T, n), bool)
    rows = np.flatnonzero(viol.any(axis=1))
    for _ in range(n):
        if not len(rows):
            break
        fixed[rows] |= viol[rows]
        xr = np.minimum(np.maximum(x[rows], lo[rows]), hi[rows])
        fr = fixed[rows]
        free = ~fr
        Hr = H[rows]
        M = Hr * (free[:, :, None] & free[:, None, :])
        M[:, np.arange(n), np.arange(n)] += fr
        rhs = np.where(free, g[rows] - np.einsum("tij,tj->ti", Hr, np.where(fr, xr, 0.0)), xr)
        x[rows] = np.linalg.solve(M, rhs[..., None])[..., 0]
        viol[rows] = ((x[rows] < lo[rows]) | (x[rows] > hi[rows])) & free
        rows = rows[viol[rows].any(axis=1) & free.any(axis=1)]
    return np.minimum(np.maximum(x, lo), hi)
