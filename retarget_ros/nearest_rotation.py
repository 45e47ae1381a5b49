"""Nearest rotation matrices of nearly orthonormal 3 x 3 matrices, fast.

The kinematic mapping orthonormalises every actor rotation trajectory after import, after the
landmark low-pass and after resampling (element-wise filtering / interpolation of rotation
matrices leaves them a little off orthonormal: up to ~0.4 in ``|R^T R - I|`` on the dances'
fast-turning arms, usually 1e-3 to 1e-1). ``filters.orthonormalize`` does it with one LAPACK SVD
per matrix, ~3 ms per 1000-frame trajectory and a tenth of the whole kinematic stage.

:func:`nearest_rotations` gives the same matrices (the orthogonal polar factor, equal to the
SVD's ``U V^T`` to ~5e-15) by Newton's polar iteration ``X <- (X + X^-T) / 2``, vectorised over
the matrices, with ``X^-T`` from the cross products of the columns (the cofactor matrix over the
determinant). It converges quadratically from a nearly orthonormal start (a deviation of 0.1
takes 5 iterations); matrices it does not suit (far from orthonormal, a reflection, not finite,
or not converged) go to ``filters.orthonormalize``.
"""

from __future__ import annotations

import numpy as np

from .filters import orthonormalize

NEWTON_MAX_DEVIATION = 0.5  # largest |R^T R - I| entry the Newton start accepts (it converges from far worse)
NEWTON_ITERATIONS = 12  # a deviation of 0.5 needs ~7
NEWTON_TOL = 1e-15  # largest entry change of a converged matrix


def _columns_cross(X: np.ndarray) -> np.ndarray:
    """The cofactor matrices (T,3,3) of (T,3,3) matrices: columns c1 x c2, c2 x c0, c0 x c1."""
    a, b, c = X[:, :, 0], X[:, :, 1], X[:, :, 2]
    C = np.empty_like(X)
    for k, (u, v) in enumerate(((b, c), (c, a), (a, b))):
        C[:, 0, k] = u[:, 1] * v[:, 2] - u[:, 2] * v[:, 1]
        C[:, 1, k] = u[:, 2] * v[:, 0] - u[:, 0] * v[:, 2]
        C[:, 2, k] = u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]
    return C


def nearest_rotations(R: np.ndarray) -> np.ndarray:
    """The nearest rotation matrices (T,3,3) to (T,3,3) matrices (as ``filters.orthonormalize``)."""
    R = np.asarray(R, float)
    X = R.reshape(-1, 3, 3).copy()
    dev = np.abs(np.einsum("tji,tjk->tik", X, X) - np.eye(3)).reshape(len(X), 9).max(axis=1, initial=0.0)
    C = _columns_cross(X)
    det = np.einsum("ti,ti->t", X[:, :, 0], C[:, :, 0])
    newton = (dev < NEWTON_MAX_DEVIATION) & (det > 0.0)  # NaN rows fail both
    active = np.flatnonzero(newton)
    for _ in range(NEWTON_ITERATIONS):
        if not len(active):
            break
        Xa = X[active]
        X_new = 0.5 * (Xa + C[active] / det[active, None, None])
        change = np.abs(X_new - Xa).reshape(len(active), 9).max(axis=1)
        X[active] = X_new
        active = active[change >= NEWTON_TOL]
        if len(active):
            C[active] = _columns_cross(X[active])
            det[active] = np.einsum("ti,ti->t", X[active, :, 0], C[active, :, 0])
    newton[active] = False  # not converged
    rest = np.flatnonzero(~newton)
    if len(rest):
        X[rest] = orthonormalize(R.reshape(-1, 3, 3)[rest])
    return X.reshape(R.shape)
