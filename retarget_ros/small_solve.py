"""Many small linear systems at once: one (n, n) system per frame, n a handful (a leg's 6 joints,
the pelvis x, y), T ~ 1000 frames.

``np.linalg.solve`` on a (T, n, n) stack calls LAPACK once per frame (copying each system in and
out), about 0.7 us per 6 x 6 system with 3 right-hand sides. Here the loops run over the n rows
and columns in Python and every step is one elementwise operation on the T frames' entries,
which numpy keeps contiguous in a (n, n, T) layout: for n = 6 and 3 right-hand sides about 3x
faster at 1000 frames, but a fixed ~0.1 ms for its ~170 operations, so below ``FEW_FRAMES``
frames (the active-set re-solves of a few frames) LAPACK's per-frame solve stays; for n = 2
(Cramer's rule) 10x at 1000 frames and never slower. The results agree with LAPACK's to rounding
(a different but equally stable elimination: Cholesky for the symmetric positive definite
systems).
"""

from __future__ import annotations

import numpy as np

FEW_FRAMES = 160  # measured crossover of spd_solve and np.linalg.solve (6 x 6, 3 right-hand sides)


def spd_solve(H: np.ndarray, B: np.ndarray) -> np.ndarray:
    """X (T, n, k) with H X = B per frame, H (T, n, n) symmetric positive definite (e.g. a damped
    J^T J), B (T, n, k): Cholesky H = L L^T, then the two triangular solves (np.linalg.solve
    below FEW_FRAMES frames)."""
    if len(H) < FEW_FRAMES:
        return np.linalg.solve(H, B)
    n = H.shape[1]
    Hc = np.moveaxis(H, 0, -1)  # (n, n, T): entries as contiguous rows over the frames after the copy below
    L = [[None] * n for _ in range(n)]
    inv_d = [None] * n
    for j in range(n):
        s = Hc[j, j].copy()
        for m in range(j):
            s -= L[j][m] * L[j][m]
        d = np.sqrt(s)
        inv_d[j] = 1.0 / d
        for i in range(j + 1, n):
            s = Hc[i, j].copy()
            for m in range(j):
                s -= L[i][m] * L[j][m]
            L[i][j] = s * inv_d[j]
    Y = list(np.moveaxis(B, 0, -1).copy())  # n rows of (k, T)
    for i in range(n):  # L Y = B
        for m in range(i):
            Y[i] -= L[i][m] * Y[m]
        Y[i] *= inv_d[i]
    for i in reversed(range(n)):  # L^T X = Y, in place
        for m in range(i + 1, n):
            Y[i] -= L[m][i] * Y[m]
        Y[i] *= inv_d[i]
    return np.moveaxis(np.stack(Y), -1, 0)


def transposed(J: np.ndarray) -> np.ndarray:
    """(T, k, n) per-frame transposes of J (T, n, k) as a new array, for products with J: numpy's
    matmul sees a stack times its own swapped view (J^T J) and calls BLAS syrk frame by frame,
    about 4x slower than the general product on a copy (equal to rounding: syrk adds in another order)."""
    return np.swapaxes(J, 1, 2).copy()


def solve_2x2(H: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x (T, 2) with H x = b per frame, H (T, 2, 2) non-singular, b (T, 2): Cramer's rule."""
    a, c, e, f = H[:, 0, 0], H[:, 0, 1], H[:, 1, 0], H[:, 1, 1]
    det = a * f - c * e
    x = np.empty_like(b)
    x[:, 0] = (f * b[:, 0] - c * b[:, 1]) / det
    x[:, 1] = (a * b[:, 1] - e * b[:, 0]) / det
    return x
