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


@pytest.mark.parametrize("ends", ["start", "end", "both"])
def test_pinned_ends_hold_the_given_com_and_eq7_inside(ends):
    """A clip that starts or ends in motion: the CoM there is pinned (no steady padding at that
    end) and Eq. 7 still holds at every interior frame."""
    p, z = _clip(400, seed=4)
    pin_a, pin_b = np.array([0.12, -0.03]), np.array([-0.05, 0.07])
    kw = {"start_xy": pin_a if ends in ("start", "both") else None, "end_xy": pin_b if ends in ("end", "both") else None}
    sol = solve_com(p, z, RATE, padding_s=3.0, **kw)
    assert sol.com_xy.shape == (400, 2)
    if kw["start_xy"] is not None:
        assert np.allclose(sol.com_xy[0], pin_a) and sol.pad_frames == 0
    else:
        assert sol.pad_frames == 300 and np.allclose(sol.com_xy_padded[0], p[0])
    if kw["end_xy"] is not None:
        assert np.allclose(sol.com_xy[-1], pin_b)
    assert np.max(eq7_residual(sol)) < 1e-9
    steady = solve_com(p, z, RATE, padding_s=3.0)
    assert np.max(np.abs(sol.com_xy - steady.com_xy)) > 0.01  # the pin really changes the solution


def test_moving_start_is_pinned_in_the_dynamic_mapping():
    """A motion whose CoM moves at frame 0 (a sway entered at full speed, like a clip trimmed
    mid-motion): the dynamic mapping pins the CoM there to the input's, so the first frame keeps
    its pelvis and the planned ZMP follows the desired one; held steady the pendulum asks for a CoM
    at rest the motion does not have."""
    from retarget_ros.dynamic_mapping import DynamicOptions, map_dynamic
    from retarget_ros.perform import synthetic_sway_motion
    from retarget_ros.robot_model import RobotModel

    g1 = RobotModel.load("g1")
    motion = synthetic_sway_motion(g1, duration_s=3.0, rate_hz=RATE, amplitude=0.03, ramp_s=0.0)
    # the desired ZMP as the clip has it (the end frames' cart-table ZMP far outside the feet is
    # not pulled inside the support), so the comparison shows the pinning alone
    # one pass: the second pass (a plan below 99 % inside) would rescue the steady one to 99.3 %
    one_pass = dict(desired_zmp_inside_margin_m=None, second_pass_below=None)
    pinned = map_dynamic(motion, g1, DynamicOptions(**one_pass))
    steady = map_dynamic(motion, g1, DynamicOptions(pin_moving_ends=False, **one_pass))
    print(pinned.summary(), "|", steady.summary())
    assert any("starts in motion" in m for m in pinned.messages)
    assert not any("in motion" in m for m in steady.messages)
    assert np.linalg.norm(pinned.motion.pelvis_position[0, :2] - motion.pelvis_position[0, :2]) < 1e-3
    assert pinned.zmp_in_support_fraction >= 0.99 > steady.zmp_in_support_fraction
    assert pinned.zmp_rms_error_m < 0.5 * steady.zmp_rms_error_m
