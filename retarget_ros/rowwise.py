"""Reductions over the short last axis of (..., k) arrays (k a handful: 2-D and 3-D vectors, a
leg's joints), the same values as numpy's reductions but column by column: numpy reduces a
short last axis row by row, several times slower on the trajectories (T ~ 1000) the mappings
batch over.
"""

from __future__ import annotations

import numpy as np


def row_sq_sum(v: np.ndarray) -> np.ndarray:
    """``np.sum(v ** 2, axis=-1)`` of (..., k) arrays, k < 8: the same values (numpy adds so few
    terms in order too)."""
    s = v[..., 0] * v[..., 0]
    for i in range(1, v.shape[-1]):
        s += v[..., i] * v[..., i]
    return s


def row_norm(v: np.ndarray) -> np.ndarray:
    """``np.linalg.norm(v, axis=-1)`` of (..., k) arrays, k < 8 (the same values)."""
    return np.sqrt(row_sq_sum(v))


def row_max_abs(a: np.ndarray) -> np.ndarray:
    """``np.max(np.abs(a), axis=-1)`` of (..., k) arrays: the same values, the columns compared
    one by one (numpy reduces a short last axis slowly)."""
    m = np.abs(a[..., 0])
    for i in range(1, a.shape[-1]):
        np.maximum(m, np.abs(a[..., i]), out=m)
    return m
