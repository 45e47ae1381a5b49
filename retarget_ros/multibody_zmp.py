"""ZMP of a robot motion from full multibody dynamics (pinocchio), not the pendulum.

Method. With q(t) the free-flyer trajectory, v and a are finite differences on the configuration
Lie group (see :func:`finite_difference_velocities`; equal to central differences of
``pinocchio.difference`` to O(dt^2)). Per frame ``computeCentroidalMomentumTimeVariation`` gives
the CoM c and the rate of the centroidal momentum h_dot = (m c'', L_dot_c) (L about the CoM,
world axes). The only external forces are gravity (at the CoM) and the ground reaction; so the
ground reaction force is f = m (c'' - g_vec) = h_dot.linear + m g e_z and its moment about the CoM
is L_dot_c. The ZMP p (on the ground z = z_g, where the horizontal moment of the reaction vanishes)
satisfies L_dot_c = (p - c) x f + tau_z e_z, whose x and y rows give::

    p_x = c_x - ((c_z - z_g) f_x + L_dot_y) / f_z
    p_y = c_y - ((c_z - z_g) f_y - L_dot_x) / f_z

With L_dot = 0 and f = m (c'' + g e_z) this is Eq. 7 of the paper. Frames with f_z < 5 % of m g (near flight; the
robot would have to be pulled down when f_z <= 0) give NaN.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.spatial.transform import Rotation

from .zmp_trajectory import ZmpTrajectory


def pin_model(robot) -> pin.Model:
    """The pinocchio model of a RobotModel (``.model``) or a pinocchio Model itself."""
    if isinstance(robot, pin.Model):
        return robot
    for name in ("model", "pin_model", "pinocchio_model"):
        m = getattr(robot, name, None)
        if isinstance(m, pin.Model):
            return m
    raise TypeError(f"no pinocchio model in {type(robot).__name__}")


def _diff_pad(x: np.ndarray, moving: tuple[bool, bool] = (False, False)) -> np.ndarray:
    """x with one extrapolated frame at each end: constant velocity (a = 0) at an end at rest,
    constant acceleration at an end that is moving (``moving``: start, end; see
    :func:`moving_ends_of`), so its central second difference is its neighbour's. a = 0 at the
    last frame of a clip that ends mid-stride put a spike into its ZMP: the velocity terms of the
    momentum rate without the acceleration that balances them."""
    start = 3 * x[:1] - 3 * x[1:2] + x[2:3] if moving[0] and len(x) >= 3 else 2 * x[:1] - x[1:2]
    end = 3 * x[-1:] - 3 * x[-2:-1] + x[-3:-2] if moving[1] and len(x) >= 3 else 2 * x[-1:] - x[-2:-1]
    return np.concatenate([start, x, end])


def moving_ends_of(q_all: np.ndarray, rate_hz: float) -> tuple[bool, bool]:
    """Whether the base of a trajectory q_all (T, 7 + nj) moves at its start / end."""
    from .robot_motion import moving_ends

    return moving_ends(np.asarray(q_all)[:, :3], rate_hz)


def finite_difference_velocities(q_all: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """v, a (T, nv) of a free-flyer trajectory q_all (T, 7 + nj) [pos, quat xyzw, joints].

    Base: pinocchio's free-flyer convention (body-frame twist): v_lin = R^T p', omega = the local
    angular velocity from log(R_t^T R_t+-1); a_lin = R^T p'' - omega x v_lin (spatial
    acceleration), a_ang = (log(R_t^T R_t+1) + log(R_t^T R_t-1)) / dt^2. Joints: central differences.
    End frames: extrapolated as :func:`_diff_pad` says (constant velocity at rest, constant
    acceleration moving).
    """
    q_all = np.asarray(q_all, float)
    T = q_all.shape[0]
    dt = 1.0 / rate_hz
    nj = q_all.shape[1] - 7
    v = np.zeros((T, 6 + nj))
    a = np.zeros((T, 6 + nj))
    if T < 2:
        return v, a
    # joints and base position
    moving = moving_ends_of(q_all, rate_hz)
    X = _diff_pad(np.concatenate([q_all[:, :3], q_all[:, 7:]], axis=1), moving)
    xd = (X[2:] - X[:-2]) / (2 * dt)
    xdd = (X[2:] - 2 * X[1:-1] + X[:-2]) / dt**2
    v[:, 6:] = xd[:, 3:]
    a[:, 6:] = xdd[:, 3:]
    # base rotation
    R = Rotation.from_quat(q_all[:, 3:7])
    Rm = R.as_matrix()
    rel_next = (R[:-1].inv() * R[1:]).as_rotvec()  # log(R_t^T R_t+1), t = 0..T-2
    fwd = np.concatenate([rel_next, rel_next[-1:]])  # frame T-1: extrapolate constant angular velocity
    bwd = np.concatenate([-rel_next[:1], -rel_next])  # log(R_t^T R_t-1) ~ -log(R_t-1^T R_t)
    omega = (fwd - bwd) / (2 * dt)
    alpha = (fwd + bwd) / dt**2
    # the ends as the positions': constant angular velocity at rest, constant acceleration moving
    alpha[0] = alpha[1] if moving[0] and T >= 3 else 0.0
    alpha[-1] = alpha[-2] if moving[1] and T >= 3 else 0.0
    v_lin = np.einsum("tji,tj->ti", Rm, xd[:, :3])
    a_lin = np.einsum("tji,tj->ti", Rm, xdd[:, :3]) - np.cross(omega, v_lin)
    v[:, :3] = v_lin
    v[:, 3:6] = omega
    a[:, :3] = a_lin
    a[:, 3:6] = alpha
    return v, a


def centroidal_dynamics(robot, q_all: np.ndarray, v: np.ndarray, a: np.ndarray, data=None, on_frame=None):
    """Per frame: CoM (T,3), h_dot linear (T,3) and angular about the CoM (T,3), world axes.
    ``on_frame(t, data)``, if given, is called after each frame's evaluation (e.g. to read frame
    placements from the same forward kinematics)."""
    model = pin_model(robot)
    data = model.createData() if data is None else data
    T = q_all.shape[0]
    com = np.empty((T, 3))
    dl = np.empty((T, 3))
    dk = np.empty((T, 3))
    f = pin.computeCentroidalMomentumTimeVariation
    for t in range(T):
        f(model, data, q_all[t], v[t], a[t])
        com[t] = data.com[0]
        dh = data.dhg
        dl[t] = dh.linear
        dk[t] = dh.angular
        if on_frame is not None:
            on_frame(t, data)
    return com, dl, dk


def zmp_from_wrench(com: np.ndarray, hdot_lin: np.ndarray, hdot_ang: np.ndarray, mass: float,
                    gravity: float = 9.81, ground_z: float = 0.0, min_fz_fraction: float = 0.05) -> np.ndarray:
    """(T, 2) ZMP on z = ground_z from the centroidal momentum rate (module doc formula).

    NaN where the vertical ground force is below ``min_fz_fraction`` x m g (near flight: the ZMP
    is undefined / arbitrarily far)."""
    f = hdot_lin + np.array([0.0, 0.0, mass * gravity])
    h = com[:, 2] - ground_z
    with np.errstate(divide="ignore", invalid="ignore"):
        px = com[:, 0] - (h * f[:, 0] + hdot_ang[:, 1]) / f[:, 2]
        py = com[:, 1] - (h * f[:, 1] - hdot_ang[:, 0]) / f[:, 2]
    out = np.column_stack([px, py])
    out[f[:, 2] <= max(min_fz_fraction * mass * gravity, 1e-6)] = np.nan
    return out


def multibody_zmp(robot, q_all: np.ndarray, rate_hz: float, ground_z: float = 0.0, data=None,
                  return_com: bool = False):
    """Multibody ZMP (T, 2) of a free-flyer trajectory q_all (T, nq) in pinocchio order.

    With ``return_com`` also returns the CoM (T, 3) computed on the way.
    """
    model = pin_model(robot)
    q_all = np.asarray(q_all, float)
    v, a = finite_difference_velocities(q_all, rate_hz)
    com, dl, dk = centroidal_dynamics(model, q_all, v, a, data)
    mass = float(sum(i.mass for i in model.inertias))
    g = float(-model.gravity.linear[2])
    zmp = zmp_from_wrench(com, dl, dk, mass, g, ground_z)
    return (zmp, com) if return_com else zmp


def motion_multibody_zmp(motion, robot, q_all: np.ndarray | None = None, ground_z: float = 0.0) -> ZmpTrajectory:
    """Multibody ZMP of a RobotMotion as a ZmpTrajectory('multibody'). ``q_all`` overrides the
    configuration (T, nq, model order) if the motion's joint order differs from the model's."""
    q = motion.q_full_all() if q_all is None else q_all
    return ZmpTrajectory(multibody_zmp(robot, q, motion.rate_hz, ground_z), motion.rate_hz, "multibody", ground_z)
