"""Marker gap filling: short gaps by cubic spline, long ones left NaN and reported.

A gap is a run of frames where a point is unseen (any coordinate NaN). A gap is filled only when
it has seen frames on both sides and lasts at most ``max_gap_fill_s`` seconds (frames counted as
``floor(max_gap_fill_s * rate_hz + 1e-9)``). The spline is the interpolating cubic spline
(not-a-knot) through the seen frames nearest the gap (up to ``context`` on each side), so it
passes exactly through the measured samples and nothing outside the gap changes.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (first, last) index pairs of the True runs of a 1-D boolean array."""
    m = np.asarray(mask, dtype=bool)
    if m.size == 0:
        return []
    d = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


def max_fill_frames(max_gap_fill_s: float, rate_hz: float) -> int:
    if max_gap_fill_s is None or max_gap_fill_s <= 0:
        return 0
    return int(np.floor(max_gap_fill_s * rate_hz + 1e-9))


def fill_gaps(
    positions: np.ndarray,
    names: list[str],
    rate_hz: float,
    max_gap_fill_s: float = 0.1,
    context: int = 12,
) -> tuple[np.ndarray, dict[str, list[tuple[int, int]]], int]:
    """Fill short gaps of (T,N,3) ``positions``.

    Returns (filled copy, long gaps {name: [(first_frame, last_frame), ...]}, number of gaps filled).
    Unfilled gaps include leading and trailing unseen runs and points never seen at all.
    """
    pos = np.array(positions, dtype=float, copy=True)
    frames = pos.shape[0]
    limit = max_fill_frames(max_gap_fill_s, rate_hz)
    long_gaps: dict[str, list[tuple[int, int]]] = {}
    filled = 0
    t_all = np.arange(frames)
    for j, name in enumerate(names):
        seen = np.isfinite(pos[:, j, :]).all(axis=1)
        if seen.all():
            continue
        pos[~seen, j, :] = np.nan  # a point is either fully seen or not
        left = []
        seen_idx = np.flatnonzero(seen)
        for a, b in runs(~seen):
            interior = a > 0 and b < frames - 1
            if interior and (b - a + 1) <= limit and seen_idx.size >= 2:
                # seen frames around the gap
                k = np.searchsorted(seen_idx, a)
                lo = seen_idx[max(0, k - context): k]
                hi = seen_idx[k: k + context]
                support = np.concatenate([lo, hi])
                if support.size >= 4:
                    spline = CubicSpline(support, pos[support, j, :], axis=0, bc_type="not-a-knot")
                else:  # too few samples for a cubic: straight line between the neighbours
                    spline = None
                gap_t = t_all[a: b + 1]
                if spline is not None:
                    pos[a: b + 1, j, :] = spline(gap_t)
                else:
                    for ax in range(3):
                        pos[a: b + 1, j, ax] = np.interp(gap_t, support, pos[support, j, ax])
                filled += 1
            else:
                left.append((int(a), int(b)))
        if left:
            long_gaps[name] = left
    return pos, long_gaps, filled
