"""Zero-phase smoothing of trajectories along time (axis 0), shared by the mappings."""

from __future__ import annotations

from itertools import accumulate

import numpy as np


def lowpass(x: np.ndarray, rate_hz: float, cutoff_hz: float, padlen: int | None = None, padtype: str = "odd") -> np.ndarray:
    """2nd-order Butterworth low-pass, forward and backward (zero phase), along axis 0.

    Returned as a copy unchanged when shorter than 16 frames or when the cut-off is within 10 %
    of Nyquist. ``padlen``: odd-extension length at the ends (None: scipy's default, 9 frames);
    it is capped at the length - 1. ``padtype``: scipy's extension at the ends ("odd" keeps the
    end slopes; "even" mirrors, so a noisy end frame does not become a slope)."""
    from scipy.signal import butter, filtfilt

    x = np.asarray(x, float)
    if len(x) < 16 or cutoff_hz >= 0.45 * rate_hz:
        return x.copy()
    b, a = butter(2, cutoff_hz / (0.5 * rate_hz))
    pad = 3 * max(len(a), len(b)) if padlen is None else padlen
    flat = x.reshape(len(x), -1)
    return filtfilt(b, a, flat, axis=0, padtype=padtype, padlen=min(pad, len(x) - 1)).reshape(x.shape)


def orthonormalize(R: np.ndarray) -> np.ndarray:
    """The nearest rotation matrices (T,3,3) to (T,3,3) matrices (SVD, determinant +1)."""
    U, _, Vt = np.linalg.svd(R)
    D = np.ones((len(R), 3))
    D[:, 2] = np.sign(np.linalg.det(U @ Vt))
    return np.einsum("tij,tj,tjk->tik", U, D, Vt)


def rate_limited_path(desired: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                      max_step: float) -> tuple[np.ndarray, np.ndarray]:
    """A 1-D path (T,) that follows ``desired`` as closely as a rate limit allows: it moves at most
    ``max_step`` per frame and stays inside [lower, upper] (per frame; +-inf: unbounded, equal
    bounds pin a frame). The band is first narrowed to what can be reached from both ends
    (forward and backward passes); then, frame after frame, the path takes the desired value
    clipped to the narrowed band and to the step from the frame before, which after that
    narrowing is always possible. Where the band is empty (the bounds ask for more than
    ``max_step`` per frame) its middle is taken and the frame flagged. Returns (path, infeasible (T,) bool)."""
    d = np.asarray(desired, float)
    # the frame loops on Python floats (the same IEEE arithmetic): numpy scalars cost ~5x more a step
    step = float(max_step)
    T = len(d)
    # forward then backward: lo[t] = max(lo[t], lo[t -+ 1] - step), hi[t] = min(hi[t], hi[t -+ 1] + step)
    # (written out: builtin max / min calls cost twice as much; ties keep lo[t] / hi[t] as they do)
    rise = lambda prev, x: prev - step if prev - step > x else x  # noqa: E731
    fall = lambda prev, x: prev + step if prev + step < x else x  # noqa: E731

    def narrowed(bound, reach):
        forward = list(accumulate(np.broadcast_to(np.asarray(bound, float), d.shape).tolist(), reach))
        return np.array(list(accumulate(reversed(forward), reach))[::-1], float)

    lo, hi = narrowed(lower, rise), narrowed(upper, fall)
    empty = lo > hi
    mid = 0.5 * (lo[empty] + hi[empty])
    lo[empty] = hi[empty] = mid
    out = [0.0] * T
    prev = None
    for t, (d_t, a, b, empty_t) in enumerate(zip(d.tolist(), lo.tolist(), hi.tolist(), empty.tolist())):
        if prev is not None and not empty_t:
            a, b = max(a, prev - step), min(b, prev + step)
        out[t] = prev = min(max(d_t, a), b) if a <= b else 0.5 * (a + b)
    return np.array(out, float), empty


class RateFilter:
    """Rate of a sampled signal by differences, first-order low-passed with time constant ``tau``
    (s; 0: unfiltered). Before two samples it reads ``initial`` (default zeros)."""

    def __init__(self, tau: float):
        self.tau = float(tau)
        self.reset()

    def reset(self, initial=None) -> None:
        self.rate = None if initial is None else np.asarray(initial, float).copy()
        self._last = None

    def update(self, dt: float, x) -> np.ndarray:
        x = np.asarray(x, float)
        if self.rate is None:
            self.rate = np.zeros_like(x)
        if self._last is not None and dt > 0:
            a = dt / (self.tau + dt) if self.tau > 0 else 1.0
            self.rate = (1 - a) * self.rate + a * (x - self._last) / dt
        self._last = x.copy()
        return self.rate
