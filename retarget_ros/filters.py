"""Zero-phase smoothing of trajectories along time (axis 0), shared by the mappings."""

from __future__ import annotations

import numpy as np


def lowpass(x: np.ndarray, rate_hz: float, cutoff_hz: float, padlen: int | None = None) -> np.ndarray:
    """2nd-order Butterworth low-pass, forward and backward (zero phase), along axis 0.

    Returned as a copy unchanged when shorter than 16 frames or when the cut-off is within 10 %
    of Nyquist. ``padlen``: odd-extension length at the ends (None: scipy's default, 9 frames);
    it is capped at the length - 1."""
    from scipy.signal import butter, filtfilt

    x = np.asarray(x, float)
    if len(x) < 16 or cutoff_hz >= 0.45 * rate_hz:
        return x.copy()
    b, a = butter(2, cutoff_hz / (0.5 * rate_hz))
    pad = 3 * max(len(a), len(b)) if padlen is None else padlen
    flat = x.reshape(len(x), -1)
    return filtfilt(b, a, flat, axis=0, padtype="odd", padlen=min(pad, len(x) - 1)).reshape(x.shape)


def orthonormalize(R: np.ndarray) -> np.ndarray:
    """The nearest rotation matrices (T,3,3) to (T,3,3) matrices (SVD, determinant +1)."""
    U, _, Vt = np.linalg.svd(R)
    D = np.ones((len(R), 3))
    D[:, 2] = np.sign(np.linalg.det(U @ Vt))
    return np.einsum("tij,tj,tjk->tik", U, D, Vt)
