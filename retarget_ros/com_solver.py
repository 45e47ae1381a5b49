"""CoM x/y from a desired ZMP by the inverted-pendulum relation (paper Sec. IV-A, Eqs. 7-12).

Eq. 7, per horizontal axis c (x or y), with the CoM height z(t) and its acceleration given::

    p(t) = c(t) - z(t) / (z''(t) + g) * c''(t)

Discretised with the central second difference (Eq. 8) at t_i = i*dt this is, for every interior
frame i, the tridiagonal row::

    -a_i c_{i-1} + (1 + 2 a_i) c_i - a_i c_{i+1} = p_i,     a_i = z_i / ((z''_i + g) dt^2)

and with the steady boundary conditions of the paper (c = p at the first and last frame, after
``padding_s`` seconds of steady padding at both ends: ZMP and z held at their end values) the whole
clip is one two-point boundary-value problem. :func:`solve_com` solves it in O(n) with LAPACK's
tridiagonal solver (``scipy.linalg.solve_banded`` with one sub/super diagonal -> ``?gtsv``), x and
y together as two right-hand sides. The matrix is strictly diagonally dominant (a_i > 0), so the
elimination is stable for any n.

:func:`solve_com_recursive` is the paper's closed form (Eqs. 9-12), kept as a reference. Its
coefficients m(t_j) grow like exp(omega * j * dt) with omega = sqrt(g / z): in float64 they overflow
after about 709 / omega seconds of (padded) clip, whatever the rate (so the frame limit grows with
the rate). Measured (bench/bench_com_solver.py, z = 0.65 +- 0.02 m, 100 Hz): works up to 17 585
clip frames (181.8 s including 2 x 3 s padding), overflows from 17 591. It raises
:class:`ComSolverOverflowError` there instead of returning NaN/inf. Up to the overflow it does NOT
lose precision: the division by m_{n-i} damps earlier errors (factor m_{n-i-1}/m_{n-i} < 1), and it
agrees with the banded solver to < 1e-14 m even at 99 % of the limit. It is ~30x slower (Python
loop: ~2.5 us/frame vs 0.07-0.2 us/frame).

Index note on Eq. 11 as printed: with m defined by Eq. 12 (m_0 = 1), the relation that holds is

    c_i = (c_n - sum_{k=1}^{n-i} m_{k-1} A_{n-k} p_{n-k} + m_{n-i-1} c_{i-1}) / m_{n-i}

(i.e. the printed m(t_k) A(t_k), m(t_{n-i}) and m(t_{n-i+1}) are read with the index one lower
and A at t_{n-k}; the printed form fails already for i = n). This follows from c_n =
m_{n-i} c_i - m_{n-i-1} c_{i-1} + sum(...) by induction on Eq. 9.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_banded

from .errors import InputError, RetargetError

GRAVITY = 9.81


class ComSolverOverflowError(RetargetError):
    """The reference recursion (Eqs. 11-12) overflowed float64: use :func:`solve_com`."""


@dataclass
class ComSolution:
    """CoM over the clip's frames (padding removed) and the padded problem it came from."""

    com_xy: np.ndarray  # (T, 2)
    com_z: np.ndarray  # (T,)
    rate_hz: float
    pad_frames: int  # padding frames before the clip (0 when the start is pinned)
    com_xy_padded: np.ndarray  # (T + padding, 2): 2*pad, fewer where an end is pinned
    zmp_padded: np.ndarray  # (T + padding, 2); a pinned end's boundary row holds the pin
    z_padded: np.ndarray
    zdd_padded: np.ndarray

    @property
    def com(self) -> np.ndarray:
        return np.column_stack([self.com_xy, self.com_z])


def second_difference(x: np.ndarray, rate_hz: float) -> np.ndarray:
    """Central second difference along axis 0 (Eq. 8); end frames copy their neighbour."""
    x = np.asarray(x, float)
    out = np.empty_like(x)
    if x.shape[0] < 3:
        out[...] = 0.0
        return out
    out[1:-1] = (x[2:] - 2.0 * x[1:-1] + x[:-2]) * rate_hz**2
    out[0] = out[1]
    out[-1] = out[-2]
    return out


def _prepare(zmp_xy, com_z, rate_hz, com_z_ddot, padding_s, g):
    zmp_xy = np.asarray(zmp_xy, float)
    com_z = np.asarray(com_z, float).reshape(-1)
    if zmp_xy.ndim != 2 or zmp_xy.shape[1] != 2:
        raise InputError(f"ZMP must be (frames, 2), got {zmp_xy.shape}")
    n = zmp_xy.shape[0]
    if com_z.shape[0] != n:
        raise InputError(f"CoM z has {com_z.shape[0]} frames, ZMP has {n}")
    if n < 3:
        raise InputError(f"the CoM solver needs at least 3 frames, got {n}")
    if rate_hz <= 0:
        raise InputError(f"rate must be positive, got {rate_hz}")
    for name, arr in (("ZMP", zmp_xy), ("CoM z", com_z)):
        bad = ~np.isfinite(arr.reshape(n, -1)).all(axis=1)
        if bad.any():
            raise InputError(f"{name} is not finite", frame=int(np.argmax(bad)))
    if np.any(com_z <= 0):
        raise InputError("CoM height must be above the ground", frame=int(np.argmax(com_z <= 0)))
    pad = round(max(padding_s, 0.0) * rate_hz)
    zp = np.concatenate([np.full(pad, com_z[0]), com_z, np.full(pad, com_z[-1])])
    pp = np.concatenate([np.repeat(zmp_xy[:1], pad, 0), zmp_xy, np.repeat(zmp_xy[-1:], pad, 0)])
    if com_z_ddot is None:
        zdd = second_difference(zp, rate_hz)
        if pad:
            zdd[:pad] = 0.0
            zdd[-pad:] = 0.0
    else:
        zdd_in = np.asarray(com_z_ddot, float).reshape(-1)
        if zdd_in.shape[0] != n:
            raise InputError(f"CoM z'' has {zdd_in.shape[0]} frames, ZMP has {n}")
        zdd = np.concatenate([np.zeros(pad), zdd_in, np.zeros(pad)])
    if np.any(zdd + g <= 0):
        raise InputError("CoM falls faster than gravity (z'' <= -g): no ZMP exists",
                         frame=int(np.argmax(zdd + g <= 0)) - pad)
    return pp, zp, zdd, pad


def pendulum_coefficient(z: np.ndarray, zdd: np.ndarray, rate_hz: float, g: float = GRAVITY) -> np.ndarray:
    """a_i = z_i / ((z''_i + g) dt^2) of the tridiagonal rows."""
    return np.asarray(z, float) * rate_hz**2 / (np.asarray(zdd, float) + g)


def solve_com(zmp_xy, com_z, rate_hz: float, com_z_ddot=None, padding_s: float = 3.0,
              g: float = GRAVITY, start_xy=None, end_xy=None) -> ComSolution:
    """CoM x, y (T, 2) whose pendulum ZMP (Eq. 7, Eq. 8 differences) is ``zmp_xy``; O(n).

    ``com_z`` (T,) is the CoM height over the clip; ``com_z_ddot`` its acceleration (default: the
    second difference of the padded height). Boundary: steady at both padded ends (c = p), the
    paper's. ``start_xy`` / ``end_xy`` (2,) (not in the paper): that end is pinned instead, c at the
    clip's first / last frame given and no padding there (a clip that starts or ends in motion --
    trimmed mid-walk or mid-step -- has no steady end: held steady, the pendulum asks the CoM to
    be far from where the motion has it, and the first or last frames cannot follow).
    """
    pp, zp, zdd, pad = _prepare(zmp_xy, com_z, rate_hz, com_z_ddot, padding_s, g)
    N = pp.shape[0]
    lo = pad if start_xy is not None else 0  # a pinned end has no padding
    hi = N - pad if end_xy is not None else N
    pp, zp, zdd = pp[lo:hi].copy(), zp[lo:hi], zdd[lo:hi]
    if start_xy is not None:
        pp[0] = np.asarray(start_xy, float)[:2]  # boundary row: c_0 = the pinned point
    if end_xy is not None:
        pp[-1] = np.asarray(end_xy, float)[:2]
    c = _boundary_value_solve(pp, zp, zdd, rate_hz, g)
    first = pad - lo
    T = N - 2 * pad
    return ComSolution(c[first:first + T], np.asarray(com_z, float).reshape(-1).copy(), rate_hz, first, c, pp, zp, zdd)


def _boundary_value_solve(pp, zp, zdd, rate_hz: float, g: float) -> np.ndarray:
    """The tridiagonal system of the module doc; its first and last rows read c = pp (the
    boundary values)."""
    N = pp.shape[0]
    a = pendulum_coefficient(zp, zdd, rate_hz, g)
    ab = np.zeros((3, N))
    ab[0, 2:] = -a[1:-1]  # super-diagonal: row i, column i+1
    ab[1, :] = 1.0 + 2.0 * a
    ab[2, :-2] = -a[1:-1]  # sub-diagonal: row i, column i-1
    ab[1, 0] = ab[1, -1] = 1.0  # boundary rows: c_0 = p_0, c_N-1 = p_N-1
    return solve_banded((1, 1), ab, pp, overwrite_ab=True, check_finite=False)


def solve_com_recursive(zmp_xy, com_z, rate_hz: float, com_z_ddot=None, padding_s: float = 3.0,
                        g: float = GRAVITY) -> ComSolution:
    """The paper's Eqs. 9-12 (index-corrected, see the module doc), same inputs as solve_com.

    O(n) but sequential Python; raises ComSolverOverflowError when m(t_j) leaves float64
    (about 709/omega seconds of padded clip).
    """
    pp, zp, zdd, pad = _prepare(zmp_xy, com_z, rate_hz, com_z_ddot, padding_s, g)
    N = pp.shape[0]
    n = N - 1  # frames t_0 .. t_n
    A = -(zdd + g) / zp / rate_hz**2  # Eq. 10
    B = 2.0 - A
    # Eq. 12: m_j = B(t_{n-j}) m_{j-1} - m_{j-2}, m_0 = 1, m_{-1} = 0; j = 0..n
    m = np.empty(n + 1)
    m_prev, m_cur = 0.0, 1.0
    m[0] = 1.0
    with np.errstate(over="ignore", invalid="ignore"):
        for j in range(1, n + 1):
            m_prev, m_cur = m_cur, B[n - j] * m_cur - m_prev
            m[j] = m_cur
    finite = np.isfinite(m)
    if not finite.all():
        j_bad = int(np.argmax(~finite))
        omega = float(np.sqrt(g / np.mean(zp)))
        raise ComSolverOverflowError(
            f"reference recursion (Eqs. 11-12) overflows float64 at m(t_{j_bad}) for a clip of {N} padded frames "
            f"({N / rate_hz:.1f} s; limit ~{709.0 / omega:.0f} s = ~{int(709.0 / omega * rate_hz)} frames at "
            f"{rate_hz:g} Hz for omega = {omega:.2f} 1/s): use solve_com (banded, no limit)")
    # S_i = sum_{k=1}^{n-i} m_{k-1} A_{n-k} p_{n-k} = sum_{l=i}^{n-1} m_{n-l-1} A_l p_l
    terms = (m[n - 1 - np.arange(n)] * A[:n])[:, None] * pp[:n]  # l = 0..n-1
    S = np.zeros((n + 1, 2))
    S[:n] = np.cumsum(terms[::-1], axis=0)[::-1]
    c = np.empty((N, 2))
    c[0] = pp[0]
    c[n] = pp[n]
    cn = c[n]
    for i in range(1, n):
        c[i] = (cn - S[i] + m[n - i - 1] * c[i - 1]) / m[n - i]
    return ComSolution(c[pad:N - pad], np.asarray(com_z, float).reshape(-1).copy(), rate_hz, pad, c, pp, zp, zdd)


def pendulum_zmp(com_xy, com_z, rate_hz: float, com_z_ddot=None, g: float = GRAVITY) -> np.ndarray:
    """Eq. 7 forward: the pendulum ZMP (T, 2) of a CoM trajectory (Eq. 8 differences; ends copy)."""
    com_xy = np.asarray(com_xy, float)
    z = np.asarray(com_z, float).reshape(-1)
    zdd = second_difference(z, rate_hz) if com_z_ddot is None else np.asarray(com_z_ddot, float)
    cdd = second_difference(com_xy, rate_hz)
    return com_xy - (z / (zdd + g))[:, None] * cdd


def eq7_residual(sol: ComSolution, g: float = GRAVITY) -> np.ndarray:
    """|p - (c - z c''/(z''+g))| at the interior padded frames (T+2pad-2, 2)."""
    c = sol.com_xy_padded
    cdd = (c[2:] - 2 * c[1:-1] + c[:-2]) * sol.rate_hz**2
    z = sol.z_padded[1:-1]
    zdd = sol.zdd_padded[1:-1]
    return np.abs(sol.zmp_padded[1:-1] - (c[1:-1] - (z / (zdd + g))[:, None] * cdd))
