"""CoM from ZMP (paper Sec. IV-A): banded BVP solver vs the paper's recursion, Eq. 7, boundaries."""

import numpy as np
import pytest

from retarget_ros.com_solver import (
    ComSolverOverflowError,
    eq7_residual,
    pendulum_zmp,
    solve_com,
    solve_com_recursive,
)
from retarget_ros.errors import InputError

RATE = 100.0


def _clip(n, rate=RATE, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    p = np.column_stack([0.05 * np.sin(2 * np.pi * 0.5 * t) + 0.01 * t + 0.01 * rng.standard_normal(n).cumsum() / np.sqrt(n),
                         0.08 * np.sin(2 * np.pi * 0.3 * t)])
    z = 0.65 + 0.02 * np.sin(2 * np.pi * 0.7 * t)
    return p, z


def test_banded_equals_paper_recursion_500_frames():
    p, z = _clip(500)
    a = solve_com(p, z, RATE)
    b = solve_com_recursive(p, z, RATE)
    assert a.com_xy.shape == (500, 2)
    assert np.max(np.abs(a.com_xy - b.com_xy)) < 1e-6
    # in fact to round-off
    assert np.max(np.abs(a.com_xy_padded - b.com_xy_padded)) < 1e-10


def test_recursion_equal_with_given_zdd_and_no_padding():
    p, z = _clip(300, seed=3)
    zdd = np.gradient(np.gradient(z, 1 / RATE), 1 / RATE)
    a = solve_com(p, z, RATE, com_z_ddot=zdd, padding_s=0.0)
    b = solve_com_recursive(p, z, RATE, com_z_ddot=zdd, padding_s=0.0)
    assert np.max(np.abs(a.com_xy - b.com_xy)) < 1e-9


def test_eq7_holds_at_interior_points():
    p, z = _clip(800, seed=1)
    sol = solve_com(p, z, RATE)
    assert np.max(eq7_residual(sol)) < 1e-9
    # independently: Eq. 7 forward on the unpadded output, interior frames
    pz = pendulum_zmp(sol.com_xy, z, RATE, com_z_ddot=sol.zdd_padded[sol.pad_frames:-sol.pad_frames])
    assert np.max(np.abs(pz[1:-1] - p[1:-1])) < 1e-9


def test_boundary_conditions_steady_padding():
    p, z = _clip(400, seed=2)
    sol = solve_com(p, z, RATE, padding_s=3.0)
    pad = sol.pad_frames
    assert pad == 300
    c = sol.com_xy_padded
    assert np.allclose(c[0], p[0]) and np.allclose(c[-1], p[-1])
    assert np.allclose(sol.zmp_padded[:pad], p[0]) and np.allclose(sol.zmp_padded[-pad:], p[-1])
    assert np.allclose(sol.z_padded[:pad], z[0]) and np.allclose(sol.zdd_padded[:pad], 0.0)
    # steady at the padded ends: velocity ~ 0
    assert np.max(np.abs(np.diff(c[:3], axis=0))) * RATE < 1e-4
    assert np.max(np.abs(np.diff(c[-3:], axis=0))) * RATE < 1e-4


def test_constant_zmp_gives_constant_com():
    n = 200
    p = np.tile([0.1, -0.02], (n, 1))
    sol = solve_com(p, np.full(n, 0.7), RATE)
    assert np.allclose(sol.com_xy, p, atol=1e-12)


def test_padding_is_a_parameter():
    p, z = _clip(300)
    a = solve_com(p, z, RATE, padding_s=1.0)
    assert a.pad_frames == 100 and a.com_xy_padded.shape == (500, 2)


def test_o_n_scaling_smoke():
    for n in (10_000, 200_000):
        p, z = _clip(n)
        sol = solve_com(p, z, RATE)
        assert sol.com_xy.shape == (n, 2) and np.isfinite(sol.com_xy).all()


def test_recursion_overflow_is_a_clear_error():
    p, z = _clip(20_000)  # 206 s padded at 100 Hz, beyond ~183 s for z = 0.65 m
    with pytest.raises(ComSolverOverflowError, match="overflows float64"):
        solve_com_recursive(p, z, RATE)
    assert np.isfinite(solve_com(p, z, RATE).com_xy).all()


def test_input_errors():
    p, z = _clip(100)
    with pytest.raises(InputError, match="frames"):
        solve_com(p, z[:50], RATE)
    bad = p.copy()
    bad[17, 1] = np.nan
    with pytest.raises(InputError, match="frame 17"):
        solve_com(bad, z, RATE)
    with pytest.raises(InputError, match="above the ground"):
        solve_com(p, -z, RATE)
