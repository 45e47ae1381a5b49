"""nearest_rotation.nearest_rotations against filters.orthonormalize (the SVD it replaces)."""

import numpy as np
import pytest

from retarget_ros.filters import orthonormalize
from retarget_ros.nearest_rotation import nearest_rotations


def test_equals_the_svd_projection():
    rng = np.random.default_rng(3)
    R = orthonormalize(rng.standard_normal((400, 3, 3)))
    X = R + rng.uniform(0.0, 0.15, (400, 1, 1)) * rng.standard_normal((400, 3, 3))  # Newton path
    X[:50] = rng.standard_normal((50, 3, 3))  # far from orthonormal, reflections: the SVD path
    X[50] = -np.eye(3)
    X[51] = np.diag([1.0, 1.0, -1.0])
    out = nearest_rotations(X)
    assert np.max(np.abs(out - orthonormalize(X))) < 1e-13
    assert np.allclose(np.linalg.det(out), 1.0)
    assert nearest_rotations(X[:0]).shape == (0, 3, 3)


def test_not_finite_input_fails_as_the_svd():
    X = np.full((2, 3, 3), np.nan)
    with pytest.raises(np.linalg.LinAlgError):
        orthonormalize(X)
    with pytest.raises(np.linalg.LinAlgError):
        nearest_rotations(X)
