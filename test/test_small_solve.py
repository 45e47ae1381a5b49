"""Batched small linear solves (small_solve) against numpy's LAPACK solve."""

import numpy as np
import pytest

from retarget_ros.small_solve import FEW_FRAMES, solve_2x2, spd_solve


@pytest.mark.parametrize("frames", [FEW_FRAMES - 1, FEW_FRAMES, 1000])
def test_spd_solve_matches_lapack(frames):
    rng = np.random.default_rng(3)
    J = rng.standard_normal((frames, 6, 6))
    J[: frames // 4, :, 2] = 0.0  # a locked joint: only the damping keeps the system regular
    H = np.swapaxes(J, 1, 2) @ J + 1e-8 * np.eye(6)
    B = rng.standard_normal((frames, 6, 3))
    X = spd_solve(H, B)
    assert X.shape == B.shape
    assert np.allclose(H @ X, B, rtol=0.0, atol=1e-9 * np.abs(X).max())
    assert np.allclose(X, np.linalg.solve(H, B), rtol=1e-6, atol=1e-9)


def test_solve_2x2_matches_lapack():
    rng = np.random.default_rng(5)
    H = rng.standard_normal((500, 2, 2)) + 2.0 * np.eye(2)
    b = rng.standard_normal((500, 2))
    assert np.allclose(solve_2x2(H, b), np.linalg.solve(H, b[:, :, None])[:, :, 0], rtol=1e-10, atol=1e-12)
