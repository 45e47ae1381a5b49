"""rowwise: the short-last-axis reductions give numpy's values to the bit (the mappings' outputs
must not move when they replace numpy's reductions)."""

import numpy as np
import pytest

from retarget_ros.rowwise import row_max_abs, row_norm, row_sq_sum


@pytest.mark.parametrize("shape", [(1, 2), (1123, 2), (281, 3), (50, 8, 2), (1123, 6), (7, 4, 3)])
def test_same_values_as_numpy(shape):
    rng = np.random.default_rng(sum(shape))
    v = rng.normal(size=shape) * 10.0 ** rng.integers(-8, 3, size=shape)
    v.flat[::11] = 0.0
    v.flat[5::13] *= -1.0
    assert np.array_equal(row_norm(v), np.linalg.norm(v, axis=-1))
    assert np.array_equal(row_sq_sum(v), np.sum(v ** 2, axis=-1))
    assert np.array_equal(row_max_abs(v), np.max(np.abs(v), axis=-1))


def test_non_finite_rows_as_numpy():
    v = np.array([[np.nan, 1.0, 2.0], [np.inf, -1.0, 0.0], [-np.inf, np.nan, 3.0]])
    assert np.array_equal(row_norm(v), np.linalg.norm(v, axis=-1), equal_nan=True)
    assert np.array_equal(row_max_abs(v), np.max(np.abs(v), axis=-1), equal_nan=True)


def test_inputs_not_changed():
    v = np.arange(12.0).reshape(4, 3) - 5.0
    before = v.copy()
    row_norm(v), row_sq_sum(v), row_max_abs(v)
    assert np.array_equal(v, before)
